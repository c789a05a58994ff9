#!/usr/bin/env bash
# A fleet on loopback: a throwaway PostgreSQL cluster in a temporary directory, the shipped
# models imported into it, and two `keygrasp serve` replicas on one database:
#   replica a: gRPC 127.0.0.1:50051, HTTP 127.0.0.1:8080
#   replica b: gRPC 127.0.0.1:50052, HTTP 127.0.0.1:8081
# Upload an exemplar to a (POST :8080/v1/exemplars) and b serves the new model version.
# Ctrl-C stops both replicas and the cluster and removes the directory.
#
#   deploy/fleet-local.sh                 # release build, runs until Ctrl-C
#   FLEET_ONESHOT=1 deploy/fleet-local.sh # starts, checks both replicas are ready, stops
#
# Needs PostgreSQL's server binaries (apt-get install postgresql). As root, the cluster runs
# as the postgres user (initdb refuses root).
set -euo pipefail
cd "$(dirname "$0")/.."

BIN=${KEYGRASP_BIN:-target/release/keygrasp}
[ -x "$BIN" ] || cargo build --release --locked
PGBIN=$(dirname "$(ls /usr/lib/postgresql/*/bin/initdb 2>/dev/null | sort -V | tail -1)" 2>/dev/null || true)
if [ ! -x "$PGBIN/initdb" ]; then
    PGBIN=$(dirname "$(command -v initdb || true)")
fi
[ -x "$PGBIN/initdb" ] || { echo "no initdb: apt-get install postgresql" >&2; exit 1; }

WORK=$(mktemp -d /tmp/keygrasp-fleet-XXXXXX)
PORT=${FLEET_PG_PORT:-55432}
PASSWORD=$(head -c 18 /dev/urandom | od -An -tx1 | tr -d ' \n')
printf '%s' "$PASSWORD" > "$WORK/pwfile"
AS=()
if [ "$(id -u)" = 0 ]; then
    chown -R postgres:postgres "$WORK"
    AS=(runuser -u postgres --)
fi
PIDS=()
cleanup() {
    for pid in "${PIDS[@]:-}"; do [ -n "$pid" ] && kill "$pid" 2>/dev/null || true; done
    wait 2>/dev/null || true
    "${AS[@]}" "$PGBIN/pg_ctl" -D "$WORK/data" -m fast -w stop >/dev/null 2>&1 || true
    rm -rf "$WORK"
}
trap cleanup EXIT INT TERM

"${AS[@]}" "$PGBIN/initdb" -D "$WORK/data" -U keygrasp -A scram-sha-256 --pwfile="$WORK/pwfile" \
    -E UTF8 --locale=C --no-sync >/dev/null
"${AS[@]}" "$PGBIN/pg_ctl" -D "$WORK/data" -l "$WORK/postgres.log" -w \
    -o "-c listen_addresses=127.0.0.1 -p $PORT -k $WORK" start >/dev/null
PGPASSWORD=$PASSWORD "$PGBIN/psql" -X -q -h 127.0.0.1 -p "$PORT" -U keygrasp -d postgres \
    -c "CREATE DATABASE keygrasp"

export KEYGRASP_STORE="postgres://keygrasp@127.0.0.1:$PORT/keygrasp"
export KEYGRASP_DB_PASSWORD=$PASSWORD
export KEYGRASP_ADMIN_TOKEN=${KEYGRASP_ADMIN_TOKEN:-fleet-local-admin-token-0123}
"$BIN" store import --from models --to "$KEYGRASP_STORE"

start() {
    local name=$1 grpc=$2 http=$3
    KEYGRASP_GRPC_ADDR=127.0.0.1:$grpc KEYGRASP_HTTP_ADDR=127.0.0.1:$http KEYGRASP_REPLICA_ID=$name \
        KEYGRASP_OUTCOMES_DIR="$WORK/outcomes-$name" \
        "$BIN" serve >"$WORK/$name.log" 2>&1 &
    PIDS+=($!)
}
start a 50051 8080
start b 50052 8081

for http in 8080 8081; do
    for _ in $(seq 1 300); do
        curl -sf "http://127.0.0.1:$http/readyz" >/dev/null 2>&1 && break
        sleep 0.2
    done
    curl -sf "http://127.0.0.1:$http/readyz" >/dev/null || {
        echo "replica on :$http is not ready; logs in $WORK" >&2
        cat "$WORK"/*.log >&2
        exit 1
    }
done
echo "fleet ready: a on :50051/:8080, b on :50052/:8081, PostgreSQL on 127.0.0.1:$PORT"
echo "admin token: $KEYGRASP_ADMIN_TOKEN"
if [ "${FLEET_ONESHOT:-0}" = 1 ]; then
    exit 0
fi
wait
