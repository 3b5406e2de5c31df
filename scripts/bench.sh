#!/usr/bin/env bash
# Runs the benchmarks (bench/bench_hfvc.cpp) and prints one table (docs/performance.md).
#   scripts/bench.sh            all of them, 10 interleaved repetitions of each micro-benchmark
#   HFVC_BENCH_REPS=3 scripts/bench.sh   fewer repetitions
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh" > /dev/null
BUILD="${HFVC_BUILD_DIR:-$ROOT/build}"
REPS="${HFVC_BENCH_REPS:-10}"
json="$(mktemp)"
trap 'rm -f "$json"' EXIT
"$BUILD/bench/hfvc_bench" --benchmark_filter='BM_Update/|BM_UpdateExtensions|BM_Floor/|BM_FloorGravity|Chain' --benchmark_repetitions="$REPS" \
  --benchmark_enable_random_interleaving=true --benchmark_format=json --benchmark_out="$json.micro" > /dev/null
"$BUILD/bench/hfvc_bench" --benchmark_filter='Latency|Simulate' --benchmark_format=json \
  --benchmark_out="$json.once" > /dev/null
"$ROOT/.venv/bin/python" "$ROOT/scripts/bench_table.py" "$json.micro" "$json.once"
rm -f "$json.micro" "$json.once"
