#!/usr/bin/env bash
# The sanitizer job: builds the library and the boundary tests with AddressSanitizer and
# UndefinedBehaviorSanitizer (HFVC_SANITIZE=ON) in build-sanitize/, then runs the fuzzers
# (10^6 update() cycles, mutated scenario files), the pipeline, supervisor, real-time and parameter
# tests and the camera-free localizer's path tests under them. Any sanitizer report fails the run. Called by .ci/run after the test command.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh" > /dev/null
BUILD="${HFVC_SANITIZE_BUILD_DIR:-$ROOT/build-sanitize}"
# the same dependencies as scripts/setup.sh's build, plus the sanitizers
PY="$ROOT/.venv/bin/python"
CMEEL_PREFIX="$("$PY" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/cmeel.prefix"
MUJOCO_DIR="$("$PY" -c 'import mujoco, os; print(os.path.dirname(mujoco.__file__))')"
# -O1 with line tables only: full debug info made the Pinocchio units take minutes each
cmake -S "$ROOT" -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_FLAGS_RELEASE="-O1 -g1" \
  -DHFVC_SANITIZE=ON -DHFVC_BUILD_BENCH=OFF -DHFVC_BUILD_PYTHON=ON -DPython_EXECUTABLE="$PY" \
  -DCMAKE_PREFIX_PATH="$CMEEL_PREFIX" -DHFVC_MUJOCO_DIR="$MUJOCO_DIR" -DHFVC_PYTHON="$PY" > /dev/null
targets=(test_fuzz test_scenario_fuzz test_pipeline test_supervisor test_realtime test_params)
cmake --build "$BUILD" --target "${targets[@]}" test_proprioceptive _hfvc
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
for t in "${targets[@]}"; do
  echo "== $t (ASan + UBSan)"
  "$BUILD/tests/$t" --gtest_brief=1
done
# The camera-free localizer: the tests that reach each of its paths (the refusals, the link-4
# search, the track, the prior, the refinement's derivative, the grid's kernel with each
# instruction set, the Pipeline with it), not the statistical ones (the whole suite takes about
# 11 minutes under the sanitizers, 14 s without).
LOCALIZER_PATHS="Localize.ExactResidualGivesTheTruePointLinks5To7:Localize.PushOnLinks1To3IsNeverLocated"
LOCALIZER_PATHS+=":Localize.PushOnLink4IsNotTakenForOneOnLinks5To7:Localize.TwoContactsAreMostlyRefused"
LOCALIZER_PATHS+=":Localize.ATrackSurvivesAShortLossAndEndsAfterTrackUpdates:Localize.AForeignTrackIsDropped"
LOCALIZER_PATHS+=":Localize.FusedUsesTheMeanOfTheCameraFixesAsItsPrior:Localize.FusedIgnoresACameraPointOlderThanCameraTimeout"
LOCALIZER_PATHS+=":LocalizeDerivative.*:LocalizeGrid.*:LocalizePipeline.FusedStopsOnAValidFixFarFromTheContactInUse"
LOCALIZER_PATHS+=":LocalizePipeline.AStaleTouchNeverEngagesOnALaterPushElsewhere:LocalizePipeline.TheCameraFreeChainNeverReadsTheMeasuredContact"
echo "== test_proprioceptive, its paths (ASan + UBSan)"
"$BUILD/tests/test_proprioceptive" --gtest_brief=1 --gtest_filter="$LOCALIZER_PATHS"

# The Python bindings' argument checks under ASan + UBSan: the instrumented module, staged as a
# package in front of the installed one, in a Python that preloads the sanitizer runtimes.
# (Leak checking is off: CPython and NumPy keep allocations alive until exit by design.)
echo "== tests/python/test_bindings_args.py (ASan + UBSan)"
STAGE="$BUILD/python-asan"
rm -rf "$STAGE" && mkdir -p "$STAGE/hfvc"
cp "$ROOT"/python/hfvc/*.py "$STAGE/hfvc/"
cp "$BUILD"/_hfvc*.so "$STAGE/hfvc/"
PRELOAD="$(g++ -print-file-name=libasan.so):$(g++ -print-file-name=libubsan.so)"
LD_PRELOAD="$PRELOAD" ASAN_OPTIONS=detect_leaks=0:abort_on_error=1 PYTHONPATH="$STAGE" \
  HFVC_EXPECT_MODULE="$STAGE/hfvc" "$PY" -m pytest -q -p no:cacheprovider "$ROOT/tests/python/test_bindings_args.py"
