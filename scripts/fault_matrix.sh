#!/usr/bin/env bash
# The fault matrix (docs/safety.md): set-up (idempotent), build, run every row of
# experiments/faults.yaml, print the table and regenerate docs/safety.md.
#   scripts/fault_matrix.sh            all rows, writes docs/safety.md
#   scripts/fault_matrix.sh --short    the CI rows only, writes nothing under docs/
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh" > /dev/null
BUILD="${HFVC_BUILD_DIR:-$ROOT/build}"
OUT="${HFVC_OUT_DIR:-$ROOT/out}/faults"
if [[ "${1:-}" == "--short" ]]; then
  exec "$ROOT/.venv/bin/python" "$ROOT/scripts/fault_matrix.py" "$BUILD/hfvc" "$OUT" --short
fi
exec "$ROOT/.venv/bin/python" "$ROOT/scripts/fault_matrix.py" "$BUILD/hfvc" "$OUT" --doc "$ROOT/docs/safety.md"
