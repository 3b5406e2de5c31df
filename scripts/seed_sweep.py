#!/usr/bin/env python3
"""Acceptance over many seeds: each shipped realistic experiment, the stiff-hand row, and
experiments 1 and 2 with localization.source fused, over N seed triples, every run held to the
realistic bounds of experiments/acceptance.yaml.

usage: seed_sweep.py [--seeds N] [--workers W] [--json PATH] [--set KEY=VALUE ...]

--set applies to every case (a variant of the law, for example
--set controller.control.posture_projection=kinematic); the value is passed as written, as
hfvc run reads it. The seeds are the sweep's own and cannot be set. A key a case sets itself
(human.stiffness in the stiff-hand case) keeps the case's value; the table says so.

Seed triple S (S = 1..N): camera.seed = S, plant.seed = S + 10, human.seed = S + 20, the
convention of the issue that found the seed sensitivity. Each run is the library in-process
through the Python bindings. Prints, per case and bounded metric: the default-seed value, the
median, the worst over the seeds, and how many seeds pass; then "P passed, F failed" over all
(case, seed, metric) checks. Exit code 1 if any run leaves a bound. Replay one run with
  hfvc run experiments/SCENARIO.yaml --out DIR [the case's --set ...] --set camera.seed=S --set plant.seed=S+10 --set human.seed=S+20
(each failing run's line prints its command).
"""
import argparse
import json
import multiprocessing as mp
import shlex
import statistics
import sys
from pathlib import Path


ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
from summarize import load_bounds  # noqa: E402

FUSED = {"localization.source": "fused", "controller.observer.gravity_fit.load": "true",
         "controller.observer.gravity_fit.scale": "true"}

# (case name, scenario, extra --set) — the shipped realistic experiments (camera and camera-free)
# and the stiff-hand row
CASES = [
    ("exp1_link6_line", "exp1_link6_line", {}),
    ("exp2_link7_circle", "exp2_link7_circle", {}),
    ("panda_link6_line", "panda_link6_line", {}),
    ("exp1 stiff hand 5000 N/m", "exp1_link6_line", {"human.stiffness": 5000}),
    ("exp1_link6_line_proprio", "exp1_link6_line_proprio", {}),
    ("exp2_link7_circle_proprio", "exp2_link7_circle_proprio", {}),
    # fused (the camera's point as the localizer's prior and gate), with the gravity fit it needs,
    # as exp2_link7_circle_proprio has (docs/method.md#fused)
    ("exp1_link6_line_fused", "exp1_link6_line", FUSED),
    ("exp2_link7_circle_fused", "exp2_link7_circle", FUSED),
]


def seeds_of(s):
    return {"camera.seed": s, "plant.seed": s + 10, "human.seed": s + 20}


def run_one(job):
    import hfvc  # in the worker

    case, scenario, extra, seed, common = job
    sets = {**common, **extra}
    if seed is not None:
        sets.update(seeds_of(seed))
    r = hfvc.run(ROOT / "experiments" / f"{scenario}.yaml", sets)
    return case, seed, r["metrics"]


def check(op, bound, v):
    return v is not None and v == v and (v <= bound if op == "<=" else v >= bound)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a scenario key for every case")
    ap.add_argument("--case", action="append", default=[], metavar="NAME",
                    help="run only this case (repeatable; default: all): " + ", ".join(c for c, _, _ in CASES))
    a = ap.parse_args()
    if a.seeds < 1:
        sys.exit(f"seed_sweep.py: --seeds must be >= 1 (got {a.seeds})")
    names = [c for c, _, _ in CASES]
    for c in a.case:
        if c not in names:
            sys.exit(f"seed_sweep.py: --case must be one of {', '.join(names)} (got '{c}')")
    cases = [c for c in CASES if not a.case or c[0] in a.case]
    common = {}
    for item in a.set:
        key, eq, value = item.partition("=")
        if not eq or not key:
            sys.exit(f"seed_sweep.py: --set must be KEY=VALUE (got '{item}')")
        if key in seeds_of(0):
            sys.exit(f"seed_sweep.py: --set {key}: the seeds are the sweep's own (S, S + 10, S + 20), "
                     "so they cannot be set")
        common[key] = value  # the raw text: hfvc reads it as YAML, exactly as hfvc run does
    if common:  # a bad key or value fails here, before any run, with hfvc validate's error
        import hfvc

        for _, scenario, extra in cases:
            try:
                hfvc.load(ROOT / "experiments" / f"{scenario}.yaml", {**common, **extra})
            except Exception as e:  # noqa: BLE001 (the library's message names the key and its range)
                sys.exit(f"seed_sweep.py: {e}")
    bounds, _ = load_bounds()
    jobs = [(c, s, e, seed, common) for c, s, e in cases for seed in [None] + list(range(1, a.seeds + 1))]
    with mp.get_context("fork").Pool(a.workers) as pool:
        results = pool.map(run_one, jobs, chunksize=1)
    by_case = {}
    for case, seed, m in results:
        by_case.setdefault(case, {})[seed] = m
    passed = failed = 0
    rows, failures = [], []
    for case, _, _ in cases:
        runs = by_case[case]
        for key, (op, bound, unit) in bounds.items():
            if key not in runs[None]:
                continue
            vals = {s: runs[s].get(key) for s in runs if s is not None}
            ok = {s: check(op, bound, v) for s, v in vals.items()}
            passed += sum(ok.values())
            failed += sum(not x for x in ok.values())
            failures += [(case, s, key, vals[s]) for s, good in ok.items() if not good]
            finite = [v for v in vals.values() if v is not None and v == v]
            worst = (max if op == "<=" else min)(finite) if finite else float("nan")
            rows.append((case, key, f"{runs[None][key]:.4g}", f"{statistics.median(finite):.4g}" if finite else "nan",
                         f"{worst:.4g}", f"{op} {bound:g} {unit}".strip(), f"{sum(ok.values())}/{len(ok)}"))
    head = ("case", "metric", "default seeds", "median", "worst", "bound", "seeds within")
    w = [max(len(r[i]) for r in rows + [head]) for i in range(len(head))]
    print(f"Realistic acceptance over {a.seeds} seed triples (camera S, plant S+10, human S+20; S = 1..{a.seeds})"
          + "".join(f" --set {shlex.quote(f'{k}={v}')}" for k, v in common.items()))
    for case, _, extra in cases:
        kept = sorted(set(extra) & set(common))
        if kept:
            print(f"  ({case} keeps its own {', '.join(f'{k}={extra[k]}' for k in kept)})")
    print("  ".join(h.ljust(w[i]) for i, h in enumerate(head)))
    print("-" * (sum(w) + 2 * (len(w) - 1)))
    for r in rows:
        print("  ".join(c.ljust(w[i]) for i, c in enumerate(r)))
    for case, s, key, v in failures:
        scen = next(sc for c, sc, _ in CASES if c == case)
        extra = next(e for c, _, e in CASES if c == case)
        sets = " ".join(f"--set {shlex.quote(f'{k}={v2}')}" for k, v2 in {**common, **extra, **seeds_of(s)}.items())
        print(f"FAIL {case} seed {s}: {key} = {v}   replay: hfvc run experiments/{scen}.yaml --out DIR {sets}")
    if a.json:
        a.json.write_text(json.dumps({c: {str(s): m for s, m in r.items()} for c, r in by_case.items()}, indent=1))
    print(f"\n{passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
