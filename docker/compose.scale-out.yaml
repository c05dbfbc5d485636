# Scale-out on one PostgreSQL store: two API nodes (no workers) behind your
# load balancer, and worker processes that run the jobs.
#   docker compose -f docker/compose.scale-out.yaml up --scale worker=4
# from the repository root. See docs/DEPLOYMENT.md.
x-beltrami: &beltrami
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: beltrami
  restart: unless-stopped
  # time for running solves to stop and go back to the queue
  stop_grace_period: 30s
  depends_on:
    postgres:
      condition: service_healthy

x-store: &store
  RUST_LOG: info
  BELTRAMI_LOG_FORMAT: json
  BELTRAMI_STORE: postgres://beltrami:beltrami@postgres:5432/beltrami
  BELTRAMI_LEASE_SECONDS: "30"
  BELTRAMI_MAX_ATTEMPTS: "3"

services:
  postgres:
    image: postgres:16
    environment:
      POSTGRES_USER: beltrami
      POSTGRES_PASSWORD: beltrami
      POSTGRES_DB: beltrami
    volumes:
      - beltrami-postgres:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "beltrami", "-d", "beltrami"]
      interval: 5s
      timeout: 3s
      retries: 10

  api-1:
    <<: *beltrami
    command: ["serve", "--workers", "0"]
    environment: *store
    ports:
      # published on the host's loopback only: the API has no authentication
      - "127.0.0.1:8081:8080"

  api-2:
    <<: *beltrami
    command: ["serve", "--workers", "0"]
    environment: *store
    ports:
      - "127.0.0.1:8082:8080"

  worker:
    <<: *beltrami
    # /healthz, /readyz and /metrics on 8080 inside the container
    command: ["worker"]
    environment:
      <<: *store
      BELTRAMI_WORKERS: "1"
    deploy:
      replicas: 2

volumes:
  beltrami-postgres:
