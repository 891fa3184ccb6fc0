# Scaling out on one machine (no cluster): two kinserve replicas sharing robots through an object store
# (SeaweedFS's S3 gateway), behind nginx on port 8000.
#   docker compose -f compose.scale.yaml up -d --build      then  curl localhost:8000/health
# Replace the access key in deploy/compose/s3.json and below before exposing it beyond this machine.
x-kinserve-env: &kinserve-env
  KINSERVE_STORE: s3://kinserve/robots-v1
  KINSERVE_S3_ENDPOINT_URL: http://seaweedfs:8333
  AWS_ACCESS_KEY_ID: kinserve
  AWS_SECRET_ACCESS_KEY: change-me-too
  AWS_REGION: us-east-1
  KINSERVE_STORE_TTL: "5"
  KINSERVE_WORKERS: "1"
  KINSERVE_LOG_FORMAT: json
  KINSERVE_MESH_CACHE_DIR: /tmp/mesh-cache  # packages' meshes copied from the store (the root is read-only)
  # KINSERVE_API_TOKEN: change-me

services:
  seaweedfs:
    image: chrislusf/seaweedfs:4.48
    command: ["server", "-dir=/data", "-s3", "-s3.config=/etc/seaweedfs/s3.json", "-volume.max=8"]
    volumes:
      - seaweedfs-data:/data
      - ./deploy/compose/s3.json:/etc/seaweedfs/s3.json:ro
    restart: unless-stopped
    healthcheck:
      test: ["CMD-SHELL", "wget -q -O /dev/null http://127.0.0.1:9333/cluster/status || exit 1"]
      interval: 5s
      timeout: 3s
      retries: 20

  bucket:  # creates the bucket once (a no-op when it exists), then exits
    image: chrislusf/seaweedfs:4.48
    entrypoint: ["/bin/sh", "-c", "echo 's3.bucket.create -name kinserve' | weed shell -master=seaweedfs:9333"]
    depends_on:
      seaweedfs: {condition: service_healthy}
    restart: "no"

  kinserve:
    build: .
    image: kinserve:latest
    environment: *kinserve-env
    read_only: true
    tmpfs: [/tmp]
    deploy:
      replicas: 2
    depends_on:
      bucket: {condition: service_completed_successfully}
    restart: unless-stopped
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/health', timeout=4)"]
      interval: 10s
      timeout: 5s
      start_period: 20s
      retries: 3

  proxy:
    image: nginx:1.27-alpine
    ports:
      - "8000:8000"
    volumes:
      - ./deploy/compose/nginx.conf:/etc/nginx/nginx.conf:ro
    depends_on:
      kinserve: {condition: service_healthy}
    restart: unless-stopped

volumes:
  seaweedfs-data:
