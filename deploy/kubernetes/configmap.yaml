# Settings every replica reads (KINSERVE_* variables; see docs/configuration.md).
apiVersion: v1
kind: ConfigMap
metadata:
  name: kinserve
  labels: {app.kubernetes.io/name: kinserve}
data:
  KINSERVE_STORE: "s3://kinserve/robots-v1"          # the bucket (and prefix) every replica shares
  KINSERVE_S3_ENDPOINT_URL: "http://seaweedfs-s3:8333" # remove for AWS S3; any S3-compatible store otherwise
  AWS_REGION: "us-east-1"
  KINSERVE_STORE_TTL: "5"                            # a delete through one replica is 404 on all within 5 s
  KINSERVE_STORE_TIMEOUT: "5"
  KINSERVE_WORKERS: "1"                              # one process per pod: replicas scale out, /metrics is whole
  KINSERVE_COMPUTE_THREADS: "2"
  KINSERVE_IK_PROCESSES: "0"                         # replicas scale out; "1" shares big IK batches with a second core (+~100 MiB)
  KINSERVE_MODEL_CACHE_BYTES: "268435456"            # 256 MiB of built models per pod
  KINSERVE_MAX_WORK_BYTES: "134217728"               # 128 MiB of working memory per request
  KINSERVE_MAX_PENDING_ANSWER_BYTES: "134217728"     # 128 MiB of answers admitted and not yet sent per pod
  KINSERVE_MAX_PENDING_BODY_BYTES: "33554432"        # 32 MiB of big request bodies held at once per pod
  KINSERVE_MAX_STREAMS: "8"                          # WebSocket streams per pod: 8 × 2.2 MiB of read buffers at most
  KINSERVE_BODY_PARSERS: "0"                         # big bodies parsed in a thread; "1" parses them in a process (+~150 MiB)
  KINSERVE_MESH_CACHE_DIR: "/tmp/mesh-cache"          # packages' meshes copied from the store (the root is read-only)
  KINSERVE_MESH_CACHE_BYTES: "134217728"             # 128 MiB of them, within /tmp's 256 MiB
  KINSERVE_LOG_FORMAT: "json"
  KINSERVE_LOG_LEVEL: "info"
