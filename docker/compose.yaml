# From the repository root:
#   docker compose -f docker/compose.yaml up
#     one process with its embedded SQLite store (the default);
#   docker compose -f docker/compose.yaml --profile scale-out up --scale worker=4
#     PostgreSQL, two API nodes (no workers) for your load balancer, and
#     worker processes that run the jobs (see docs/DEPLOYMENT.md); the API
#     nodes need a tokens file, docker/tokens (tenant:sha256-of-token lines).
x-beltrami: &beltrami
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: beltrami
  restart: unless-stopped
  # time for running solves to stop and go back to the queue
  stop_grace_period: 30s
  healthcheck:
    test: ["CMD", "curl", "-fsS", "-o", "/dev/null", "http://127.0.0.1:8080/healthz"]
    interval: 30s
    timeout: 3s
    start_period: 10s
    retries: 3

x-store: &store
  RUST_LOG: info
  BELTRAMI_LOG_FORMAT: json
  BELTRAMI_STORE: postgres://beltrami:beltrami@postgres:5432/beltrami
  BELTRAMI_LEASE_SECONDS: "30"
  BELTRAMI_MAX_ATTEMPTS: "3"

x-api: &api
  <<: *store
  BELTRAMI_TOKENS: /run/secrets/tokens

x-after-postgres: &after-postgres
  postgres:
    condition: service_healthy

services:
  # --- one process, embedded store --------------------------------------
  beltrami:
    <<: *beltrami
    ports:
      # published on the host's loopback only, and served without tokens
      # (every client is the `anonymous` tenant); to serve a network, drop
      # BELTRAMI_INSECURE_NO_AUTH and give a tokens file as the API nodes
      # below do
      - "127.0.0.1:8080:8080"
    volumes:
      - beltrami-data:/data
    environment:
      RUST_LOG: info
      BELTRAMI_LOG_FORMAT: json
      BELTRAMI_INSECURE_NO_AUTH: "true"

  # --- scale-out on PostgreSQL ------------------------------------------
  postgres:
    profiles: [scale-out]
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
    profiles: [scale-out]
    depends_on: *after-postgres
    command: ["serve", "--workers", "0"]
    environment: *api
    secrets: [tokens]
    ports:
      - "127.0.0.1:8081:8080"

  api-2:
    <<: *beltrami
    profiles: [scale-out]
    depends_on: *after-postgres
    command: ["serve", "--workers", "0"]
    environment: *api
    secrets: [tokens]
    ports:
      - "127.0.0.1:8082:8080"

  worker:
    <<: *beltrami
    profiles: [scale-out]
    depends_on: *after-postgres
    # only /healthz, /readyz and /metrics, on 8080 inside the container
    command: ["worker"]
    environment:
      <<: *store
      BELTRAMI_WORKERS: "1"
    deploy:
      replicas: 2

secrets:
  tokens:
    file: ./tokens

volumes:
  beltrami-data:
  beltrami-postgres:
