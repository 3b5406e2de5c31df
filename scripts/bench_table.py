#!/usr/bin/env python3
"""Formats the Google Benchmark JSON of scripts/bench.sh as one table.

usage: bench_table.py MICRO.json ONCE.json
MICRO: repeated runs (medians are reported); ONCE: latency distribution and simulation.
"""
import json
import platform
import statistics
import sys
from collections import defaultdict


def load(path):
    return json.load(open(path))


def main(micro_path, once_path):
    micro, once = load(micro_path), load(once_path)
    runs = defaultdict(list)
    for b in micro["benchmarks"]:
        if b.get("run_type") == "iteration":
            runs[b["run_name"]].append(b["real_time"])  # microseconds
    med = {k: statistics.median(v) for k, v in runs.items()}
    ctx = micro["context"]
    print(f"machine: {ctx.get('num_cpus')} x {ctx.get('mhz_per_cpu')} MHz, {platform.platform()}")
    print(f"medians of {len(next(iter(runs.values())))} interleaved repetitions\n")
    print("mean time per call (Google Benchmark), median over the repetitions:")
    print(f"{'LWR4, engaged':34s} {'update [us]':>12s} {'floor [us]':>11s} {'update/floor':>13s}")
    for link, cd in ((6, 0), (7, 0), (7, 1)):
        u, f = med[f"BM_Update/{link}/{cd}"], med[f"BM_Floor/{link}"]
        label = f"contact on link {link}" + (", central difference" if cd else "")
        print(f"{label:34s} {u:12.2f} {f:11.2f} {u / f:13.2f}")
    names = {0: "none (= link 7, central difference)", 1: "gravity fit (load + scale)",
             2: "K_PN + K_JL, kinematic projector", 3: "gravity fit, K_PN + K_JL kinematic"}
    if "BM_UpdateExtensions/0" in med:
        print("\nextensions on (link 7, central difference), update [us] and against none:")
        for v, label in names.items():
            u = med.get(f"BM_UpdateExtensions/{v}")
            if u is not None:
                print(f"{label:34s} {u:12.2f} {u / med['BM_UpdateExtensions/0']:11.2f}x")
    g = med.get("BM_FloorGravityPass")
    if g is not None:
        print(f"(the floor's gravity pass alone: {g:.2f} us; update() skips it when the robot reports gravity)")
    print()
    print(f"{'serial chain, n joints':34s} {'update [us]':>12s} {'floor [us]':>11s} {'update/floor':>13s}")
    for n in (7, 14, 28, 56):
        u, f = med[f"BM_UpdateChain/{n}"], med[f"BM_FloorChain/{n}"]
        print(f"{'n = ' + str(n):34s} {u:12.2f} {f:11.2f} {u / f:13.2f}")
    print()
    per_call = {b["name"].split("/")[1]: b for b in once["benchmarks"] if b["name"].startswith("BM_Latency/")}
    print("median of 1e5 individually timed calls, update and floor interleaved (robust to VM preemption):")
    for link in ("6", "7"):
        b = per_call[link]
        print(f"{'contact on link ' + link:34s} {b['median_us']:12.2f} {b['floor_median_us']:11.2f} {b['ratio']:13.2f}")
    print()
    for b in once["benchmarks"]:
        name = b["name"]
        if name.startswith("BM_Latency/"):
            link = name.split("/")[1]
            print(f"latency, 1e5 calls, link {link}: median {b['median_us']:.2f} us, p99 {b['p99_us']:.2f} us, "
                  f"p99.9 {b['p999_us']:.2f} us ({b['p999_over_median']:.1f}x median), max {b['max_us']:.0f} us")
    whats = {"0": "loop + in-memory log", "1": "loop + log + log.npy (default)", "2": "loop + log + log.csv"}
    for b in once["benchmarks"]:
        name = b["name"]
        if name.startswith("BM_SimulateExperiment2") and b.get("aggregate_name") == "median":
            what = whats[name.split("/")[1]]
            print(f"experiment 2 (43.5 s simulated), {what}: {b['real_time'] / 1000:.3f} s wall, "
                  f"{b['real_time_factor']:.1f}x real time (median of 5)")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(*sys.argv[1:])
