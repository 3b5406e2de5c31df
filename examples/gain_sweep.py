#!/usr/bin/env python3
"""hfvc example: run a scenario, change a gain, plot the result.

Runs experiment 1 (realistic) with three values of the force loop's speed limit
(controller.control.max_force_speed, 0.1 m/s by default) through the Python bindings
(`hfvc.run`, the same simulation as `hfvc run`), and plots the true contact force against F_d. The limit sets how
fast the arm gives way to the person's sudden extra push at 7.5 s, so the peak force there
changes. (k_f barely changes anything here: in steady state the loop drives F_hat to F_d for
any gain, and the extra push saturates the speed.) Writes out/gain_sweep/force_vs_speed_limit.png.

    .venv/bin/python examples/gain_sweep.py      (after ./scripts/run_experiments.sh or
                                                   ./scripts/test.sh has installed the bindings)
"""
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import hfvc  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "experiments" / "exp1_link6_line.yaml"
OUT = ROOT / "out" / "gain_sweep"

fig, ax = plt.subplots(figsize=(8, 4))
for v in (0.05, 0.1, 0.2):  # [m/s]
    result = hfvc.run(SCENARIO, {"controller.control.max_force_speed": v})
    log, metrics = result["log"], result["metrics"]  # columns as in docs/simulation.md#log-format
    push = (log["t"] > 7.5) & (log["t"] < 8.2)
    print(f"max_force_speed = {v} m/s: RMS(|F| - F_d) = {metrics['rms_force_error']:.3f} N, "
          f"peak |F| during the extra push {log['F_norm'][push].max():.1f} N")
    ax.plot(log["t"], log["F_norm"], lw=0.8, label=f"|F|, max_force_speed = {v} m/s")
ax.plot(log["t"], log["F_d"], "k--", lw=1, label="F_d")
ax.set_xlabel("t [s]")
ax.set_ylabel("force [N]")
ax.set_xlim(0, 9.5)
ax.legend()
ax.grid(alpha=0.3)
fig.tight_layout()
OUT.mkdir(parents=True, exist_ok=True)
fig.savefig(OUT / "force_vs_speed_limit.png", dpi=120)
print(f"figure: {OUT / 'force_vs_speed_limit.png'}")
