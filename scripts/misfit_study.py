#!/usr/bin/env python3
"""How well a sustained misfit separates one hand from two, without a camera (docs/method.md#misfit).

Runs, in the project's .venv, camera-free experiment 1 (experiments/exp1_link6_line_proprio.yaml)
  - one hand:  the first N draws of sweeps/robustness_lwr4_proprio.yaml (random people, poses,
               contacts on links 5-7, robots: +-10 % mass, 0-1 kg payload, friction x0.5-2);
  - two hands: the same draws with a second hand (human2.*) at a random reachable point of a random
               link in 4..7, pushing within 30 deg of its inward normal, there from the start;
all with the misfit stop off (supervisor.max_misfit = 0), and replays on each log the
supervisor's misfit test (include/hfvc/supervisor/supervisor.hpp) for a grid of thresholds T,
windows and horizons:
  s <- s + (dt / misfit_window) (1[loc_fit > T] - s), from 0 at engagement, for misfit_horizon;
  the arm stops (misfit) the first cycle s > 1/2.
Up to that cycle the run with the stop is the run without it, so the replay gives the stop's
first firing exactly; the run's outcome without it (within the sweep's bounds or not) says
whether that stop spares a good run. The logs are not kept; per run, the engaged loc_fit series
are (DIR/fits.npz, with DIR/table.json). DIR must be new or this study's (its marker file).

    .venv/bin/python scripts/misfit_study.py --samples 200 --workers 2 --out out/misfit_study
"""
import argparse
import json
import math
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

SWEEP = ROOT / "sweeps" / "robustness_lwr4_proprio.yaml"
THRESHOLDS = [0.04, 0.05, 0.07, 0.1]  # [N m]
WINDOWS = [0.25, 0.5, 1.0]  # [s]
# the second hand: a link in 4..7, a reachable point on it, a push of 5-30 N within 30 deg of the
# inward normal (as the sweep's own contact draw), at least 5 cm from the first hand on one link
SECOND_LINKS = (4, 5, 6, 7)
PUSH_N = (5.0, 30.0)
CONE_DEG = 30.0
MIN_SEPARATION = 0.05  # [m]
STRETCHES = [(0.0, 0.3), (0.3, 1.0), (1.0, 3.0), (3.0, 6.0)]  # [s] after engagement


def second_hand(hfvc, scenario, sets, rng):
    q0 = np.asarray(sets["robot.q0"], dtype=float)
    for _ in range(50):
        link = int(rng.choice(SECOND_LINKS))
        c = hfvc.sample_contact(scenario.model, q0, link, int(rng.integers(1, 2**31 - 1)), *PUSH_N, CONE_DEG)
        if c is None:
            continue
        p = [float(v) for v in c["point_link"]]
        if link == sets["human.link"] and np.linalg.norm(np.subtract(p, sets["human.point"])) < MIN_SEPARATION:
            continue
        f = np.asarray(c["force"])
        return {"human2.link": link, "human2.point": p, "human2.direction": [float(v) for v in f / np.linalg.norm(f)]}
    return None


def run_one(job):
    import hfvc

    from hfvc import sweep

    kind, i, sets, spec = job
    t0 = time.perf_counter()
    try:
        scenario = hfvc.load(spec["base"], sets)
        result = hfvc.run_scenario(scenario)
    except Exception as e:  # noqa: BLE001 (recorded: a draw the loader refuses)
        return {"kind": kind, "i": i, "error": f"{type(e).__name__}: {e}"}
    log = result["log"]
    state = log["state"].astype(int)
    eng = state == 1
    r = np.stack([log[f"r{j + 1}"] for j in range(7)], axis=1)
    names = hfvc.enum_names()["stop_reason"]
    return {"kind": kind, "i": i, "t": log["t"][eng], "fit": log["loc_fit"][eng], "rnorm": np.linalg.norm(r[eng], axis=1),
            "dt": float(log["t"][1] - log["t"][0]),
            "engaged": bool(eng.any()), "first_engage": float(log["t"][eng][0]) if eng.any() else None,
            "stops": sorted({names[int(v)] for v in log["stop_reason"][state == 2]}),
            "link2": sets.get("human2.link", 0), "link": sets["human.link"], "wall": time.perf_counter() - t0,
            "metrics": {k: float(v) for k, v in result["metrics"].items() if isinstance(v, (int, float))},
            "bounds_ok": bool(sweep.evaluate(result, scenario, spec)["bounds_ok"])}  # as the sweep judges it


def first_stop(t, fit, T, window, horizon, dt):
    """The supervisor's misfit test replayed on a log's engaged cycles (t, fit; dt the log's
    period, which must be the control period: log_decimation 1): the time after engagement at
    which it first stops (None: never). As in Supervisor::step, the cycle that engages does not
    count, s starts at 0 and counts while in_mode <= horizon, and a cycle without a fit (the
    localizer scored no push: the pipeline gives the supervisor none, and the log holds a fit of
    exactly 0) leaves s as it is. Engaged stretches are told apart by a gap in t."""
    s, a, t0 = 0.0, dt / window, None
    for k in range(len(t)):
        if k == 0 or t[k] - t[k - 1] > 1.5 * dt:
            s, t0 = 0.0, t[k]  # the engaging cycle
            continue
        if t[k] - t0 > horizon + 1e-9 or fit[k] == 0.0:
            continue
        s += a * ((fit[k] > T) - s)
        if s > 0.5:
            return float(t[k] - t0)
    return None


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--seed", type=int, default=None, help="the draws' master seed (default: the sweep's, 7)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "misfit_study")
    a = ap.parse_args()
    if a.samples < 1:
        ap.error(f"--samples: must be at least 1 (got {a.samples})")
    if a.workers < 1:
        ap.error(f"--workers: must be at least 1 (got {a.workers})")
    import hfvc
    from hfvc import sweep

    marker = a.out / ".hfvc_misfit_study"
    if a.out.exists() and not marker.exists():
        sys.exit(f"misfit_study: {a.out} exists and was not written by this study (no {marker.name}); choose a new folder")
    a.out.mkdir(parents=True, exist_ok=True)
    marker.write_text("written by scripts/misfit_study.py\n")
    spec = sweep.load_spec(SWEEP)
    spec["samples"] = a.samples
    if a.seed is not None:
        spec["seed"] = a.seed
    draws = sweep.draw_samples(spec)
    scenario = hfvc.load(spec["base"])  # the sweep's base: the model for the second hands
    jobs = []
    for i, sets in enumerate(draws):
        # the stop off: the replay gives its first firing, and the run's own outcome without it
        sets = {**sweep.scenario_sets(sets, spec), "controller.supervisor.max_misfit": 0}
        jobs.append(("one", i, sets, spec))
        h2 = second_hand(hfvc, scenario, sets, np.random.default_rng([99, spec["seed"], i]))
        if h2 is not None:
            jobs.append(("two", i, {**sets, **h2}, spec))
    t0 = time.perf_counter()
    with mp.get_context("spawn").Pool(a.workers) as pool:
        runs = pool.map(run_one, jobs, chunksize=1)
    errors = [r for r in runs if "error" in r]
    runs = [r for r in runs if "error" not in r]
    print(f"{len(runs)} runs in {time.perf_counter() - t0:.0f} s ({len(errors)} refused by the loader)")
    default = hfvc.SupervisorParams()
    table = []
    one = [r for r in runs if r["kind"] == "one"]
    two = [r for r in runs if r["kind"] == "two"]
    good = [r for r in one if r["engaged"] and r["bounds_ok"]]
    bad = [r for r in one if r["engaged"] and not r["bounds_ok"]]
    pairs = [r for r in two if r["engaged"]]
    print(f"one hand: {len(one)} runs, {len(good)} engaged within the sweep's bounds, {len(bad)} engaged out of them, "
          f"{len(one) - len(good) - len(bad)} never engaged")
    print(f"two hands: {len(two)} runs, {len(pairs)} engaged")
    print("window [s]  T [N m]  horizon [s] | one hand, within bounds, stopped | out of bounds, stopped | "
          "two hands stopped | after [s] median, max")
    for horizon in (default.misfit_horizon, math.inf):
        for w in WINDOWS:
            for T in THRESHOLDS:
                stop = {id(r): first_stop(r["t"], r["fit"], T, w, horizon, r["dt"]) for r in good + bad + pairs}
                fired = lambda rs: [stop[id(r)] for r in rs if stop[id(r)] is not None]  # noqa: E731
                dl = fired(pairs)
                row = {"window": w, "T": T, "horizon": horizon, "good": len(good), "good_stopped": len(fired(good)),
                       "bad": len(bad), "bad_stopped": len(fired(bad)), "pairs": len(pairs), "pairs_stopped": len(dl),
                       "delay_median": float(np.median(dl)) if dl else None, "delay_max": float(max(dl)) if dl else None}
                table.append(row)
                mark = " <- the default" if (w, T, horizon) == (default.misfit_window, default.max_misfit,
                                                                  default.misfit_horizon) else ""
                d = f"{row['delay_median']:.2f}, {row['delay_max']:.2f}" if dl else "-"
                print(f"{w:10.2f}  {T:7.3f}  {horizon:11.2f} | {row['good_stopped']:4d} / {len(good):<4d} | "
                      f"{row['bad_stopped']:4d} / {len(bad):<4d} | {len(dl):4d} / {len(pairs):<4d} | {d}{mark}")
    # the default rule: which good runs it stops, and how the pairs it does not stop end
    rule = (default.max_misfit, default.misfit_window, default.misfit_horizon)
    hit = {id(r): first_stop(r["t"], r["fit"], rule[0], rule[1], rule[2], r["dt"]) for r in good + pairs}
    print(f"\nthe default rule: good one-hand runs it stops: " + (", ".join(
        f"sample {r['i']} (link {r['link']}, force RMS {r['metrics'].get('rms_force_error', math.nan):.2f} N, "
        f"after {hit[id(r)]:.2f} s)" for r in good if hit[id(r)] is not None) or "none"))
    left = [r for r in pairs if hit[id(r)] is None]
    from collections import Counter
    reasons = Counter(x for r in left for x in (r["stops"] or ["none (engaged to the end)"]))
    print(f"two-hand touches it does not stop: {len(left)}; their stops (a run may have several): " +
          ", ".join(f"{k} {v}" for k, v in reasons.most_common()))
    print("\nthe median fit of each engaged run per stretch of the touch [N m]: p5 / median / p95")
    for lo, hi in STRETCHES:
        cells = []
        for rs in ([r for r in one if r["engaged"]], pairs):
            med = []
            for r in rs:
                m = (r["t"] >= r["t"][0] + lo) & (r["t"] < r["t"][0] + hi) & (r["fit"] > 0.0)  # scored cycles
                if m.sum() >= 50:
                    med.append(float(np.median(r["fit"][m])))
            cells.append(" / ".join(f"{v:.3f}" for v in np.percentile(med, [5, 50, 95])) + f" ({len(med)} runs)"
                         if med else "-")
        print(f"  {lo:.1f}-{hi:.1f} s: one hand {cells[0]}; two hands {cells[1]}")
    (a.out / "table.json").write_text(json.dumps({"table": table, "errors": errors, "runs": [
        {k: v for k, v in r.items() if k not in ("t", "fit", "rnorm")} for r in runs]}, indent=1))
    np.savez_compressed(a.out / "fits.npz", **{f"{r['kind']}_{r['i']}_{n}": r[n] for r in runs for n in ("t", "fit", "rnorm")})
    print(f"\nwrote {a.out}/table.json and fits.npz")


if __name__ == "__main__":
    main()
