#!/usr/bin/env python3
"""Prints the metrics of several hfvc runs as one table, with the bounds of experiments/acceptance.yaml.

usage: summarize.py RUN_DIR [RUN_DIR ...]
A bound is "realistic" or "ideal" (10x tighter) by the run's name; PASS/FAIL is printed per cell.
"""
import json
import sys
from pathlib import Path

import yaml

ACCEPTANCE = Path(__file__).resolve().parent.parent / "experiments" / "acceptance.yaml"


def load_bounds(path=ACCEPTANCE):
    spec = yaml.safe_load(Path(path).read_text())
    bounds = {k: (b["op"], float(b["value"]), b.get("unit", "")) for k, b in spec["bounds"].items()}
    return bounds, set(spec.get("tighten", []))


def main(dirs):
    BOUNDS, TIGHTEN = load_bounds()
    rows, failures = [], 0
    for d in dirs:
        s = json.loads((Path(d) / "summary.json").read_text())
        ideal = s["scenario"].endswith("_ideal")
        vals = {k: v["value"] for k, v in s["metrics"].items()}
        for key, (op, bound, unit) in BOUNDS.items():
            if key not in vals or vals[key] is None:
                continue
            b = bound / 10 if (ideal and key in TIGHTEN) else bound
            v = vals[key]
            ok = v is not None and (v <= b if op == "<=" else v >= b)
            failures += not ok
            rows.append((s["scenario"], key, f"{v:.4g}", f"{op} {b:g} {unit}".strip(), "PASS" if ok else "FAIL"))
    w = [max(len(r[i]) for r in rows + [("scenario", "metric", "value", "bound", "")]) for i in range(5)]
    line = "  ".join(h.ljust(w[i]) for i, h in enumerate(("scenario", "metric", "value", "bound", "")))
    print(line)
    print("-" * len(line))
    for r in rows:
        print("  ".join(c.ljust(w[i]) for i, c in enumerate(r)))
    print(f"\n{len(rows) - failures} passed, {failures} failed")
    return failures


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
