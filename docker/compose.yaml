# `docker compose -f docker/compose.yaml up` from the repository root.
services:
  beltrami:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: beltrami
    ports:
      # published on the host's loopback only: the API has no authentication
      - "127.0.0.1:8080:8080"
    volumes:
      - beltrami-data:/data
    environment:
      RUST_LOG: info
      BELTRAMI_LOG_FORMAT: json
    restart: unless-stopped
    # time for running solves to stop and go back to the queue
    stop_grace_period: 30s
    healthcheck:
      test: ["CMD", "curl", "-fsS", "-o", "/dev/null", "http://127.0.0.1:8080/healthz"]
      interval: 30s
      timeout: 3s
      start_period: 10s
      retries: 3

volumes:
  beltrami-data:
