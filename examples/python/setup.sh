#!/usr/bin/env bash
# Creates a venv with grpcio, grpcio-tools, numpy and Pillow, and generates the Python stubs
# from proto/ into examples/python/gen/ (not committed: regenerate after a proto change).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="${KEYGRASP_PY_VENV:-/tmp/kg-py-venv}"
python3 -m venv "$venv"
"$venv/bin/pip" install --quiet grpcio grpcio-tools numpy pillow
rm -rf "$here/gen" && mkdir -p "$here/gen"
"$venv/bin/python" -m grpc_tools.protoc \
  -I "$here/../../proto" \
  --python_out="$here/gen" --grpc_python_out="$here/gen" \
  keygrasp/v1/keygrasp.proto
echo "stubs in $here/gen; run: $venv/bin/python $here/client.py --help"
