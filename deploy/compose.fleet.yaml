# NOT RUN HERE: these machines have no Docker engine and no Envoy; deploy/fleet-local.sh is
# the loopback fleet the tests and the README use. A fleet: PostgreSQL, two keygrasp replicas
# on it, Envoy in front hashing on the robot's `x-robot-id` metadata (see deploy/README.md).
#   export KEYGRASP_ADMIN_TOKEN=$(openssl rand -hex 24) KEYGRASP_DB_PASSWORD=$(openssl rand -hex 24)
#   docker compose -f deploy/compose.fleet.yaml run --rm seed      # 1: database up, models imported
#   docker compose -f deploy/compose.fleet.yaml up -d               # 2: both replicas and Envoy
# gRPC through Envoy on :50051, Envoy admin on :9901; each replica's HTTP on :8081 and :8082.
x-keygrasp: &keygrasp
  build:
    context: ..
    dockerfile: Dockerfile
  image: keygrasp:latest
  environment: &keygrasp-env
    KEYGRASP_STORE: postgres://keygrasp@postgres:5432/keygrasp
    KEYGRASP_DB_PASSWORD_FILE: /run/secrets/db_password
    KEYGRASP_ADMIN_TOKEN: ${KEYGRASP_ADMIN_TOKEN:-}
    KEYGRASP_LOG_FORMAT: json
  secrets: [db_password]
  depends_on:
    postgres: { condition: service_healthy }
  stop_grace_period: 30s
services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: keygrasp
      POSTGRES_DB: keygrasp
      POSTGRES_PASSWORD_FILE: /run/secrets/db_password
    secrets: [db_password]
    volumes: [pgdata:/var/lib/postgresql/data]
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "keygrasp", "-d", "keygrasp"]
      interval: 2s
      retries: 30
  seed:
    <<: *keygrasp
    # Idempotent: a second run finds every model version in place and changes nothing.
    command: ["store", "import", "--from", "/srv/keygrasp/models", "--to", "postgres://keygrasp@postgres:5432/keygrasp"]
    restart: "no"
  # Each replica's id and address are what another replica names to a client that sends it
  # a session it does not hold (FAILED_PRECONDITION, metadata x-keygrasp-session-owner).
  keygrasp-a:
    <<: *keygrasp
    environment:
      <<: *keygrasp-env
      KEYGRASP_REPLICA_ID: keygrasp-a
      KEYGRASP_ADVERTISE_ADDR: keygrasp-a:50051
    ports: ["8081:8080"]
  keygrasp-b:
    <<: *keygrasp
    environment:
      <<: *keygrasp-env
      KEYGRASP_REPLICA_ID: keygrasp-b
      KEYGRASP_ADVERTISE_ADDR: keygrasp-b:50051
    ports: ["8082:8080"]
  envoy:
    image: envoyproxy/envoy:v1.31-latest
    volumes: [./fleet/envoy.yaml:/etc/envoy/envoy.yaml:ro]
    ports: ["50051:50051", "9901:9901"]
    depends_on: [keygrasp-a, keygrasp-b]
secrets:
  db_password:
    environment: KEYGRASP_DB_PASSWORD
volumes:
  pgdata: {}
