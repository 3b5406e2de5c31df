#!/usr/bin/env bash
# The main job: set-up (idempotent), build, run the paper's two experiments in their realistic
# and ideal variants, both without a camera (proprioceptive localization), and experiment 1 on a
# second arm (Franka Panda), with a rendered video of the two realistic runs, print the metrics table,
# then the realistic bounds over 20 seed triples (default seeds, median, worst), then both
# experiments on a Franka FR3 through libfranka against franky-sim, and leave logs and figures
# under out/.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh"
BUILD="${HFVC_BUILD_DIR:-$ROOT/build}"
OUT="${HFVC_OUT_DIR:-$ROOT/out}"
dirs=()
for s in exp1_link6_line exp1_link6_line_ideal exp2_link7_circle exp2_link7_circle_ideal panda_link6_line \
         exp1_link6_line_proprio exp2_link7_circle_proprio; do
  # a video (run.mp4) of each realistic experiment: about 9 s and 51 s to render (README "Video");
  # HFVC_SKIP_VIDEO=1 skips them, `build/hfvc render out/<scenario>` renders any other
  video=()
  if [[ "${HFVC_SKIP_VIDEO:-0}" != 1 && ( $s == exp1_link6_line || $s == exp2_link7_circle ) ]]; then video=(--video); fi
  "$BUILD/hfvc" run "$ROOT/experiments/$s.yaml" --out "$OUT/$s" "${video[@]}" > /dev/null
  dirs+=("$OUT/$s")
done
echo
"$ROOT/.venv/bin/python" "$ROOT/scripts/summarize.py" "${dirs[@]}" || true
echo
# the same bounds over 20 seed triples: the default-seed value, the median and the worst
"$ROOT/.venv/bin/python" "$ROOT/scripts/seed_sweep.py" --seeds "${HFVC_SEEDS:-20}" || true
echo
# the two experiments on a Franka FR3 through libfranka, against franky-sim (a libfranka-protocol
# FR3 simulator, 1 kHz wall-clock: about 70 s; HFVC_SKIP_FRANKA=1 skips them). README "Run on a Franka FR3".
if [[ "${HFVC_SKIP_FRANKA:-0}" != 1 ]]; then
  for s in fr3_link6_line fr3_link7_circle; do
    "$ROOT/.venv/bin/python" -m hfvc.franka_experiment "$ROOT/experiments/$s.yaml" --out "$OUT/$s" || true
  done
  echo
fi
echo "Logs (log.npy; 'hfvc run --log csv' for text), metrics (summary.json), figures (*.png, paper_comparison.png)"
echo "and videos (run.mp4) are in: $OUT/<scenario>/"
