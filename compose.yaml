# The intended deployment: kinserve beside other lab tools, robots kept in a named volume.
#   docker compose up -d        then  curl localhost:8000/health
services:
  kinserve:
    build: .
    image: kinserve:latest
    ports:
      - "8000:8000"
    environment:
      KINSERVE_WORKERS: "2"            # worker processes in this container (they share /data)
      KINSERVE_LOG_LEVEL: info
      # KINSERVE_API_TOKEN: change-me  # require a token for loading/deleting robots
      # KINSERVE_CORS_ORIGINS: '["http://lab-dashboard.local"]'
    volumes:
      - kinserve-data:/data
    restart: unless-stopped
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/health', timeout=4)"]
      interval: 30s
      timeout: 5s
      start_period: 20s
      retries: 3

volumes:
  kinserve-data:
