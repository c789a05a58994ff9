# syntax=docker/dockerfile:1.7
# keygrasp service image.
#   docker build -t keygrasp .
#   docker run -p 50051:50051 -p 8080:8080 -e KEYGRASP_ADMIN_TOKEN=... keygrasp
# Stage 1 builds the release binary (protox compiles the protos: no protoc needed);
# stage 2 is a slim Debian with the binary, the shipped models and a non-root user.

FROM rust:1.95-slim-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock build.rs ./
COPY proto ./proto
COPY src ./src
COPY benches ./benches
COPY examples ./examples
COPY tests ./tests
# BuildKit caches the registry and target dir between builds, so a source edit rebuilds
# only this crate.
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    cargo build --release --locked --bin keygrasp \
 && cp target/release/keygrasp /usr/local/bin/keygrasp

FROM debian:bookworm-slim AS runtime
# grpc_health_probe is not packaged; the healthcheck uses the HTTP /healthz with curl.
RUN apt-get update \
 && apt-get install -y --no-install-recommends curl ca-certificates \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --home-dir /srv/keygrasp --create-home keygrasp
WORKDIR /srv/keygrasp
COPY --from=build /usr/local/bin/keygrasp /usr/local/bin/keygrasp
COPY --chown=keygrasp:keygrasp models ./models
COPY config/keygrasp.toml /etc/keygrasp/keygrasp.toml
USER keygrasp
# MALLOC_ARENA_MAX: glibc gives each thread that allocates its own arena, and the planner's
# threads keep them; two arenas keep the resident memory flat (deploy/README.md, Soak).
ENV KEYGRASP_CONFIG=/etc/keygrasp/keygrasp.toml \
    KEYGRASP_MODELS_DIR=/srv/keygrasp/models \
    KEYGRASP_OUTCOMES_DIR=/srv/keygrasp/models/outcomes \
    KEYGRASP_LOG_FORMAT=json \
    MALLOC_ARENA_MAX=2
EXPOSE 50051 8080
# /models is where deployments mount a persistent store (uploaded exemplars survive restarts).
VOLUME ["/srv/keygrasp/models"]
HEALTHCHECK --interval=15s --timeout=3s --start-period=20s --retries=3 \
  CMD curl -fsS http://127.0.0.1:8080/healthz || exit 1
# SIGTERM makes the server finish requests in flight, then exit.
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/local/bin/keygrasp"]
CMD ["serve"]
