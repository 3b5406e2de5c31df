#!/usr/bin/env python3
"""Bitwise comparison of the shipped experiments' results, before and after a change.

    scripts/compare_metrics.py run HFVC_BINARY DIR     # runs every shipped experiment into DIR/<name>
    scripts/compare_metrics.py diff DIR_A DIR_B        # exit 0 iff every metric and event is bitwise equal

`run` writes DIR/<name>/summary.json and log.npy with the given binary (run it once with the
binary built before the change, once after). `diff` compares every metric and event of each
summary.json as IEEE doubles (JSON keeps 17 significant digits: a round-trip), and the log
columns present in both, value for value, and prints every difference. A refactoring that
claims "behaviour unchanged" must give no difference.
"""
import json
import pathlib
import struct
import subprocess
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
SHIPPED = ["exp1_link6_line", "exp1_link6_line_ideal", "exp2_link7_circle", "exp2_link7_circle_ideal",
           "panda_link6_line"]


def run(binary, out):
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for name in SHIPPED:
        r = subprocess.run([binary, "run", str(ROOT / "experiments" / f"{name}.yaml"), "--out", str(out / name),
                            "--no-plots"], capture_output=True, text=True)
        if r.returncode != 0:
            sys.exit(f"{name}: hfvc run failed ({r.returncode}): {r.stderr.strip()}")
        print(f"{name}: {out / name}")


def bits(x):
    return struct.pack("<d", float(x))


def diff(a, b):
    a, b = pathlib.Path(a), pathlib.Path(b)
    differences = 0
    for name in SHIPPED:
        sa = json.loads((a / name / "summary.json").read_text())
        sb = json.loads((b / name / "summary.json").read_text())
        for section in ("metrics", "events"):
            ka, kb = set(sa[section]), set(sb[section])
            for k in sorted(ka ^ kb):
                print(f"{name}: {section}.{k} only in {'A' if k in ka else 'B'}")
                differences += 1
            for k in sorted(ka & kb):
                va = sa[section][k]["value"] if section == "metrics" else sa[section][k]
                vb = sb[section][k]["value"] if section == "metrics" else sb[section][k]
                if va is None or vb is None:
                    same = va is None and vb is None
                else:
                    same = bits(va) == bits(vb)
                if not same:
                    print(f"{name}: {section}.{k}: {va!r} != {vb!r}")
                    differences += 1
        la, lb = np.load(a / name / "log.npy"), np.load(b / name / "log.npy")
        common = [c for c in la.dtype.names if c in lb.dtype.names]
        for c in sorted(set(la.dtype.names) ^ set(lb.dtype.names)):
            print(f"{name}: log column {c} only in {'A' if c in la.dtype.names else 'B'}")
        if len(la) != len(lb):
            print(f"{name}: log rows {len(la)} != {len(lb)}")
            differences += 1
            continue
        for c in common:
            x, y = la[c], lb[c]
            same = (x.view(np.uint64) == y.view(np.uint64)) if x.dtype == np.float64 else (x == y)
            if not same.all():
                i = int(np.argmin(same))
                print(f"{name}: log {c} differs from row {i} ({x[i]!r} != {y[i]!r}), {int((~same).sum())} rows")
                differences += 1
        print(f"{name}: {len(sa['metrics'])} metrics, {len(sa['events'])} events, {len(common)} log columns x {len(la)} rows compared")
    print("bitwise equal" if differences == 0 else f"{differences} differences")
    return 0 if differences == 0 else 1


if __name__ == "__main__":
    if len(sys.argv) != 4 or sys.argv[1] not in ("run", "diff"):
        sys.exit(__doc__)
    if sys.argv[1] == "run":
        run(sys.argv[2], sys.argv[3])
    else:
        sys.exit(diff(sys.argv[2], sys.argv[3]))
