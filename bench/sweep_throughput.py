#!/usr/bin/env python3
"""Throughput of `hfvc sweep` on this machine: the same samples on 1 and on 2 local Ray workers
(docs/sweeps.md#throughput). Each sample is experiment 2 (43.5 s simulated) at fresh seeds.

usage: .venv/bin/python bench/sweep_throughput.py [--samples 20] [--base experiments/exp2_link7_circle.yaml]

Prints, per worker count: the wall time of the sweep (Ray's start excluded: it is started before
the clock), the samples a second, and the speed-up of 2 workers over 1. Scratch folders in /tmp.
"""
import argparse
import tempfile
import time
from pathlib import Path

import ray
import yaml

from hfvc import sweep

ROOT = Path(__file__).resolve().parents[1]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=20)
    ap.add_argument("--base", default=str(ROOT / "experiments" / "exp2_link7_circle.yaml"))
    a = ap.parse_args()
    results = {}
    with tempfile.TemporaryDirectory(prefix="hfvc_sweep_bench_") as tmp:
        spec = Path(tmp) / "bench.yaml"
        spec.write_text(yaml.safe_dump({"name": "throughput", "base": a.base, "samples": a.samples, "seed": 11,
                                        "sample": {"camera.seed": "seed", "plant.seed": "seed", "human.seed": "seed"},
                                        "bounds": "acceptance"}))
        for workers in (1, 2):
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
            t0 = time.perf_counter()
            _, _, rows, _ = sweep.run_sweep(spec, Path(tmp) / f"w{workers}", workers=workers)
            wall = time.perf_counter() - t0
            ray.shutdown()
            sim = sum(r.get("sim_wall_time", 0.0) for r in rows.values())
            results[workers] = wall
            print(f"{workers} worker(s): {len(rows)} samples in {wall:.1f} s = {len(rows) / wall:.2f} samples/s "
                  f"(each run {sim / len(rows):.2f} s of simulation on average)")
    print(f"speed-up of 2 workers over 1: {results[1] / results[2]:.2f}x")


if __name__ == "__main__":
    main()
