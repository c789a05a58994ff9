#!/usr/bin/env bash
# Soak (a bench, not CI): 4 clients at a fixed rate for 30 minutes against an in-process
# server; prints RSS slope, errors and p99. Arguments are passed on, e.g.
#   bench/soak.sh --minutes 5 --rate 1
set -euo pipefail
cd "$(dirname "$0")/.."
exec nice cargo run --locked --release --example soak -- --clients 4 --minutes 30 --rate 0.5 "$@"
