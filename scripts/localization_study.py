#!/usr/bin/env python3
"""The camera-free localizer's accuracy study (docs/method.md#proprioceptive-accuracy).

usage: localization_study.py --out DIR [--contacts N] [--friction-contacts M] [--workers W]
                             [--scenario experiments/exp1_link6_line.yaml]

Runs build/hfvc_localization_study (one random posture, touchable point and push per contact,
in the scenario's realistic plant) for links 4-7 of the LWR4 with the link-side torque sensors
(N contacts per link; link 4 with localization.proprioceptive.min_link = 4, as the default
excludes it), and for links 5-7 with the motor-side torque (joint friction in the residual),
without and with the friction model (M contacts per link). Writes DIR/<case>_link<k>.csv,
DIR/table.md (the table of docs/method.md) and DIR/error_cdf.png, and prints the table.
DIR must be new or an earlier study's output (it holds the marker file .hfvc_localization_study).
"""
import argparse
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
BINARY = ROOT / "build" / "hfvc_localization_study"
MARKER = ".hfvc_localization_study"
CASES = {
    "link_side": "link-side torque sensors (LWR4)",
    "motor_side": "motor-side torque, joint friction in r, no friction model",
    "motor_side_model": "motor-side torque, with the plant's friction as the model",
}


def out_dir(path):
    p = Path(path)
    if p.exists() and not (p / MARKER).exists():
        sys.exit(f"localization_study: {p} exists and was not written by this study (no {MARKER}); choose a new folder")
    p.mkdir(parents=True, exist_ok=True)
    (p / MARKER).write_text("written by scripts/localization_study.py\n")
    return p


def run(job):
    scenario, out, case, link, n = job
    csv = out / f"{case}_link{link}.csv"
    tmp = csv.with_suffix(".csv.part")
    tmp.unlink(missing_ok=True)  # an interrupted study's (the folder is this study's: its marker)
    cmd = [str(BINARY), str(scenario), str(tmp), "--link", str(link), "--contacts", str(n), "--torque", case]
    if link < 5:
        cmd += ["--min-link", str(link)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {r.stderr.strip()}")
    tmp.replace(csv)
    return case, link, csv


def load(csv):
    d = np.genfromtxt(csv, delimiter=",", names=True, dtype=None, encoding="utf-8")
    return d


def stats(d, link):
    n = len(d)
    valid = d["status"] == "valid"
    correct = valid & (d["est_link"] == link)
    err = d["error"][valid]
    conv = d["converge_time"]
    row = {
        "contacts": n,
        "fixed": valid.mean(),
        "correct_of_fixed": correct.sum() / max(valid.sum(), 1),
        "median_cm": 100 * np.median(err) if err.size else np.nan,
        "p95_cm": 100 * np.percentile(err, 95) if err.size else np.nan,
        "conv_median_ms": 1e3 * np.nanmedian(conv) if np.isfinite(conv).any() else np.nan,
        "conv_p95_ms": 1e3 * np.percentile(np.where(np.isfinite(conv), conv, np.inf), 95),
        "within_50ms": np.mean(np.isfinite(conv) & (conv <= 0.05)),
        "us_mean": d["update_us_mean"].mean(),
    }
    return row


def table(rows):
    head = ("| case | link | contacts | fixed at the end | correct link (of fixed) | median error | p95 error | "
            "converged (median, p95) | converged within 50 ms | update (mean) |")
    lines = [head, "|" + "---|" * 10]
    for (case, link), s in rows:
        p95c = "never" if not np.isfinite(s["conv_p95_ms"]) else f"{s['conv_p95_ms']:.0f} ms"
        lines.append(
            f"| {case} | {link} | {s['contacts']} | {100 * s['fixed']:.1f} % | {100 * s['correct_of_fixed']:.2f} % | "
            f"{s['median_cm']:.2f} cm | {s['p95_cm']:.2f} cm | {s['conv_median_ms']:.0f} ms, {p95c} | "
            f"{100 * s['within_50ms']:.1f} % | {s['us_mean']:.0f} us |")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--contacts", type=int, default=1000)
    ap.add_argument("--friction-contacts", type=int, default=300)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scenario", default=str(ROOT / "experiments" / "exp1_link6_line.yaml"))
    a = ap.parse_args()
    for flag, v in (("--contacts", a.contacts), ("--friction-contacts", a.friction_contacts), ("--workers", a.workers)):
        if v < 1:
            sys.exit(f"localization_study: {flag} must be >= 1 (got {v})")
    if not BINARY.exists():
        sys.exit(f"localization_study: {BINARY} is missing; run ./scripts/setup.sh")
    out = out_dir(a.out)
    jobs = [(a.scenario, out, "link_side", k, a.contacts) for k in (4, 5, 6, 7)]
    jobs += [(a.scenario, out, c, k, a.friction_contacts) for c in ("motor_side", "motor_side_model") for k in (5, 6, 7)]
    with ThreadPoolExecutor(max_workers=a.workers) as pool:
        done = list(pool.map(run, jobs))
    rows = []
    for case, link, csv in done:
        rows.append(((case, link), stats(load(csv), link)))
    md = table(rows)
    (out / "table.md").write_text(md + "\n")
    print(md)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4), sharey=True)
    for ax, case in zip(axes, CASES):
        for (c, link), _ in rows:
            if c != case:
                continue
            d = load(out / f"{case}_link{link}.csv")
            err = np.sort(100 * d["error"][d["status"] == "valid"])
            if err.size:
                ax.step(err, np.arange(1, err.size + 1) / len(d), where="post", label=f"link {link}")
        ax.set_xscale("log")
        ax.set_xlim(0.01, 50)
        ax.axvline(1.0, color="0.6", lw=0.8, ls="--")
        ax.axvline(3.0, color="0.6", lw=0.8, ls=":")
        ax.set_title(CASES[case], fontsize=9)
        ax.set_xlabel("position error of the fix [cm]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("share of contacts (fixed, error <= x)")
    fig.suptitle("Camera-free contact localization, LWR4, realistic plant: error CDF per link (at the end of the hold)")
    fig.tight_layout()
    fig.savefig(out / "error_cdf.png", dpi=110)
    print(f"table: {out / 'table.md'}; figure: {out / 'error_cdf.png'}")


if __name__ == "__main__":
    main()
