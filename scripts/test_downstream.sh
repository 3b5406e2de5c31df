#!/usr/bin/env bash
# Installs hfvc from BUILD into a temporary prefix, builds examples/downstream against the
# installed package with find_package(hfvc CONFIG), and runs it. Used by ctest
# (downstream_package); also a recipe for your own project.
#   scripts/test_downstream.sh BUILD_DIR
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BUILD="$(cd "$1" && pwd)"
WORK="$BUILD/downstream"
rm -rf "$WORK"
cmake --install "$BUILD" --prefix "$WORK/install" > /dev/null
PY="$ROOT/.venv/bin/python"
CMEEL_PREFIX="$("$PY" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/cmeel.prefix"
cmake -S "$ROOT/examples/downstream" -B "$WORK/build" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH="$WORK/install;$CMEEL_PREFIX" > /dev/null
cmake --build "$WORK/build" > /dev/null
"$WORK/build/hfvc_downstream" "$ROOT/models/lwr4.urdf"
