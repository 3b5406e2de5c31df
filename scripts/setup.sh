#!/usr/bin/env bash
# Idempotent set-up for hfvc: Debian build tools, the project-local .venv with the
# pinned PyPI packages (Pinocchio, Eigen, yaml-cpp, MuJoCo via cmeel / the mujoco wheel),
# then a CMake configure + build in build/, then the Python bindings installed into .venv with
# one pip command (scikit-build-core, pyproject.toml). Quick when nothing changed.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
BUILD_DIR="${HFVC_BUILD_DIR:-$ROOT/build}"
BUILD_TYPE="${HFVC_BUILD_TYPE:-Release}"

log() { printf '[setup] %s\n' "$*" >&2; }

# 1. System packages from Debian (compiler, CMake, Ninja, GoogleTest, Google Benchmark, nlohmann-json;
# for the videos: ffmpeg with libx264, and Mesa's EGL with its software renderer, llvmpipe).
need=()
for p in g++ cmake ninja-build libgtest-dev libbenchmark-dev nlohmann-json3-dev \
         ffmpeg libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0; do
  dpkg -s "$p" >/dev/null 2>&1 || need+=("$p")
done
if ((${#need[@]})); then
  log "installing Debian packages: ${need[*]}"
  if [ "$(id -u)" -ne 0 ]; then SUDO=sudo; else SUDO=; fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}" >/dev/null
fi

# 2. Project-local Python environment with the exact versions of requirements.lock.
lock_sha="$(sha256sum requirements.lock | cut -d' ' -f1)"
stamp=".venv/.hfvc-requirements-sha256"
if [ ! -x .venv/bin/python ] || [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$lock_sha" ]; then
  log "creating .venv from requirements.lock"
  python3 -m venv .venv
  .venv/bin/python -m pip install -q --disable-pip-version-check -r requirements.lock
  echo "$lock_sha" > "$stamp"
fi
PY=.venv/bin/python
CMEEL_PREFIX="$($PY -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/cmeel.prefix"
MUJOCO_DIR="$($PY -c 'import mujoco, os; print(os.path.dirname(mujoco.__file__))')"

# 3. Configure (only when needed) and build.
if [ ! -f "$BUILD_DIR/CMakeCache.txt" ]; then
  log "configuring $BUILD_DIR ($BUILD_TYPE)"
  cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE="$BUILD_TYPE" \
    -DCMAKE_PREFIX_PATH="$CMEEL_PREFIX" -DHFVC_MUJOCO_DIR="$MUJOCO_DIR" \
    -DHFVC_PYTHON="$ROOT/$PY" ${HFVC_CMAKE_ARGS:-} >/dev/null
fi
log "building"
cmake --build "$BUILD_DIR" -j"$(nproc)"

# 4. The Python bindings (python/): one pip command, rebuilt only when a source changed. The
# scikit-build-core build folder (build/python-*) is kept, so a rebuild is incremental.
src_sha="$(find src include python apps cmake CMakeLists.txt pyproject.toml -type f -not -name '*.pyc' -print0 |
           sort -z | xargs -0 sha256sum | sha256sum | cut -d' ' -f1)"
py_stamp=".venv/.hfvc-bindings-sha256"
if [ ! -f "$py_stamp" ] || [ "$(cat "$py_stamp")" != "$src_sha" ]; then
  log "installing the Python bindings (pip install --no-build-isolation .)"
  $PY -m pip install -q --disable-pip-version-check --no-build-isolation --no-deps "$ROOT"
  echo "$src_sha" > "$py_stamp"
fi
