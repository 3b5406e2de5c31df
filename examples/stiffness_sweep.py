#!/usr/bin/env python3
"""hfvc example: the paper's fixed force gain against the stiffness-aware one, over hand stiffness.

Runs experiment 1 (realistic) through the Python bindings for several hand stiffnesses, with
controller.control.stiffness.enabled true and false, and prints the RMS force error and the
median stiffness estimate K_hat while engaged. This is the table of docs/method.md#stiffness.
Plots |F| and K_hat for the stiffest hand to out/stiffness_sweep/stiff_hand.png.

    .venv/bin/python examples/stiffness_sweep.py [K ...]     (default K: 500 1000 2000 5000)

Needs the bindings (./scripts/run_experiments.sh or ./scripts/test.sh installs them).
About 1 s per run.
"""
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import hfvc  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "experiments" / "exp1_link6_line.yaml"
OUT = ROOT / "out" / "stiffness_sweep"
BOUND = 1.5  # [N] the realistic RMS force-error bound (experiments/acceptance.yaml)

stiffnesses = [float(k) for k in sys.argv[1:]] or [500.0, 1000.0, 2000.0, 5000.0]
runs = {}
print(f"{'K [N/m]':>8} {'fixed k_f [N]':>14} {'aware [N]':>10} {'median K_hat [N/m]':>19}")
for K in stiffnesses:
    row = {}
    for enabled in (False, True):
        r = hfvc.run(SCENARIO, {"human.stiffness": K, "controller.control.stiffness.enabled": enabled})
        row[enabled] = r
    log = row[True]["log"]
    engaged = log["state"] == 1
    K_hat = np.median(log["K_hat"][engaged])
    e_off, e_on = (row[b]["metrics"]["rms_force_error"] for b in (False, True))
    flag = lambda e: "*" if e > BOUND else " "  # noqa: E731
    print(f"{K:8.0f} {e_off:13.3f}{flag(e_off)} {e_on:9.3f}{flag(e_on)} {K_hat:19.0f}")
    runs[K] = row
print(f"(* above the {BOUND} N bound)")

K = max(stiffnesses)
fig, (a0, a1) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
for enabled, style in ((False, "tab:red"), (True, "tab:blue")):
    log = runs[K][enabled]["log"]
    a0.plot(log["t"], log["F_norm"], color=style, lw=0.7,
            label=f"|F|, {'stiffness-aware' if enabled else 'fixed'} k_f")
log = runs[K][True]["log"]
a0.plot(log["t"], log["F_d"], "k--", lw=1, label="F_d")
a0.set_ylabel("force [N]")
a0.set_title(f"experiment 1, hand stiffness {K:.0f} N/m")
a0.legend(fontsize=8)
a1.plot(log["t"], log["K_hat"], color="tab:blue", lw=1, label="K_hat")
a1.axhline(K, color="k", ls=":", lw=1, label="true K (not seen by the robot)")
a1.set_ylabel("stiffness [N/m]")
a1.set_xlabel("t [s]")
a1.legend(fontsize=8)
for a in (a0, a1):
    a.grid(alpha=0.3)
fig.tight_layout()
OUT.mkdir(parents=True, exist_ok=True)
fig.savefig(OUT / "stiff_hand.png", dpi=120)
print(f"figure: {OUT / 'stiff_hand.png'}")
