# syntax=docker/dockerfile:1
#
# beltrami: build with `docker build -f docker/Dockerfile -t beltrami .` from
# the repository root (the build context is the whole checkout, less what
# .dockerignore leaves out).

# --- build ------------------------------------------------------------------
FROM rust:1-slim-bookworm AS build
WORKDIR /src
# Everything the crate compiles from: Cargo.toml, Cargo.lock, src/ and the
# SQL migrations that sqlx embeds at compile time.
COPY . .
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    cargo build --release --locked \
 && install -m 0755 target/release/beltrami /usr/local/bin/beltrami

# --- run --------------------------------------------------------------------
FROM debian:bookworm-slim
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends ca-certificates curl \
 && rm -rf /var/lib/apt/lists/*
RUN groupadd --system --gid 10001 beltrami \
 && useradd --system --uid 10001 --gid beltrami --home-dir /data --no-create-home \
      --shell /usr/sbin/nologin beltrami \
 && mkdir -p /data \
 && chown beltrami:beltrami /data
COPY --from=build /usr/local/bin/beltrami /usr/local/bin/beltrami

# Listen on every interface of the container; the embedded SQLite store in /data.
ENV BELTRAMI_ADDR=0.0.0.0:8080 BELTRAMI_DATA=/data
VOLUME ["/data"]
WORKDIR /data
USER beltrami
EXPOSE 8080
HEALTHCHECK --interval=30s --timeout=3s --start-period=10s --retries=3 \
  CMD ["curl", "-fsS", "-o", "/dev/null", "http://127.0.0.1:8080/healthz"]
# SIGTERM stops it gracefully: no new requests, running jobs back to the queue.
STOPSIGNAL SIGTERM
ENTRYPOINT ["beltrami"]
CMD ["serve"]
