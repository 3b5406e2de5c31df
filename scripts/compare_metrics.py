#!/usr/bin/env python3
"""Bitwise comparison of the shipped experiments' results, before and after a change.

    scripts/compare_metrics.py run HFVC_BINARY SOURCE_ROOT DIR   # every shipped run into DIR/<name>
    scripts/compare_metrics.py diff DIR_A DIR_B                  # exit 0 iff everything is bitwise equal

`run` runs, with the given binary and the scenario files of SOURCE_ROOT (the checkout that
binary was built from: a change may rename keys), the five shipped experiments and every row of
experiments/faults.yaml (one fault injected each: the fault, stop and hold paths), and writes
DIR/<name>/summary.json and log.npy. Run it once for the revision before the change (e.g. a
`git worktree` of it), once after. `diff` compares every metric and event of each summary.json
as IEEE doubles (JSON keeps 17 significant digits: a round-trip), and every log column value
for value; a metric, an event or a log column present on one side only is a difference too.
A refactoring that claims "behaviour unchanged" must give none.
"""
import json
import pathlib
import struct
import subprocess
import sys

import numpy as np
import yaml

SHIPPED = ["exp1_link6_line", "exp1_link6_line_ideal", "exp2_link7_circle", "exp2_link7_circle_ideal",
           "panda_link6_line"]


def runs(source):
    """(name, scenario file, --set pairs): the shipped experiments, then the fault rows."""
    source = pathlib.Path(source)
    for name in SHIPPED:
        yield name, source / "experiments" / f"{name}.yaml", {}
    spec = yaml.safe_load((source / "experiments" / "faults.yaml").read_text())
    for i, row in enumerate(spec["rows"]):
        yield f"fault{i:02d}", source / "experiments" / f"{row['scenario']}.yaml", row.get("set") or {}


def names(source):
    return [name for name, _, _ in runs(source)]


def run(binary, source, out):
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for name, scenario, sets in runs(source):
        cmd = [binary, "run", str(scenario), "--out", str(out / name), "--no-plots"]
        for k, v in sets.items():
            cmd += ["--set", f"{k}={v}"]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            sys.exit(f"{name}: hfvc run failed ({r.returncode}): {r.stderr.strip()}")
        print(f"{name}: {out / name}")


def bits(x):
    return struct.pack("<d", float(x))


def diff(a, b):
    a, b = pathlib.Path(a), pathlib.Path(b)
    differences = 0
    in_a = sorted(p.parent.name for p in a.glob("*/summary.json"))
    in_b = sorted(p.parent.name for p in b.glob("*/summary.json"))
    for name in sorted(set(in_a) ^ set(in_b)):
        print(f"{name}: a run only in {'A' if name in in_a else 'B'}")
        differences += 1
    for name in sorted(set(in_a) & set(in_b)):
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
            differences += 1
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
    if sys.argv[1:2] == ["run"] and len(sys.argv) == 5:
        run(sys.argv[2], sys.argv[3], sys.argv[4])
    elif sys.argv[1:2] == ["diff"] and len(sys.argv) == 4:
        sys.exit(diff(sys.argv[2], sys.argv[3]))
    else:
        sys.exit(__doc__)
