#!/usr/bin/env bash
# The test command: set-up (idempotent), build, then every test through ctest.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh"
# test-only: Debian's Chromium, which renders the sweep report headless (ctest sweep)
if ! dpkg -s chromium >/dev/null 2>&1; then
  echo "[test] installing Debian's chromium (for the sweep report test)" >&2
  if [ "$(id -u)" -ne 0 ]; then SUDO=sudo; else SUDO=; fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium >/dev/null
fi
cd "${HFVC_BUILD_DIR:-$ROOT/build}"
ctest --output-on-failure -j"$(nproc)" "$@"
