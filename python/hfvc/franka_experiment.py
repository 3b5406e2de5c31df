"""A full FR3 experiment on the simulator: server, bridge, ground truth, metrics.

    python -m hfvc.franka_experiment SCENARIO.yaml --out DIR [--set key=value ...] [--kill-server-at T] [--lockstep]

Starts `python -m hfvc.franka_sim` (franky-sim + the simulated person) as a subprocess on a free
loopback address, runs the bridge against it in this process (over libfranka's protocol, as on a
robot), always stops the server, then merges the server's ground truth into the bridge's log by
libfranka's message id and computes the metrics of `hfvc run` from it (summary.json). The
controller never sees the truth: the bridge has finished before the truth file is read.

DIR gets log.npy (the bridge's log, the ground-truth columns filled in), truth.csv and
summary.json (metrics, stops, timing, exit status). Exit code 0 if the run completed; 1 if the
bridge failed (the folder is then DIR-failed-<time>).
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from . import franka as bridge


class Server:
    """The simulator subprocess; stop() always kills it (also on an exception in `with`)."""

    def __init__(self, scenario_path, sets, truth_path, startup_timeout=60.0, person=True, lockstep=False):
        cmd = [sys.executable, "-m", "hfvc.franka_sim", str(scenario_path), "--truth", str(truth_path)]
        if not person:
            cmd.append("--no-person")
        if lockstep:
            cmd.append("--lockstep")
        for k, v in sets.items():
            cmd += ["--set", f"{k}={v}"]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     start_new_session=True)
        self.address = None
        self.lines = []
        deadline = time.monotonic() + startup_timeout
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                break
            self.lines.append(line.rstrip())
            if line.startswith("hfvc-franka-sim: listening on "):
                self.address = line.split()[-1]
                break
        if self.address is None:
            self.stop()
            err = self.proc.stderr.read() if self.proc.stderr else ""
            raise RuntimeError("the simulator did not start: " + " | ".join(self.lines) + err[-2000:])
        threading.Thread(target=self._drain, daemon=True).start()

    def _drain(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())

    def kill(self):
        """Kills the server at once (the failure test: a robot that vanishes mid-run)."""
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)

    def stop(self):
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
                self.proc.wait(timeout=10)
            except (subprocess.TimeoutExpired, ProcessLookupError):
                self.kill()
        self.proc.wait()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def read_truth(path):
    import numpy as np
    if not Path(path).exists() or Path(path).stat().st_size == 0:
        return None
    a = np.genfromtxt(path, delimiter=",", names=True)
    return a if a.size > 1 else None


def merge_truth(log, truth):
    """Fills the log's ground-truth columns from the server's rows with the same message id."""
    cols = bridge.log_columns()
    c = {n: i for i, n in enumerate(cols)}
    if truth is None or log.shape[0] == 0:
        return log
    ids = truth["message_id"].astype(np.int64)
    order = np.argsort(ids, kind="stable")
    ids, truth = ids[order], truth[order]
    want = log[:, c["message_id"]]
    ok = np.isfinite(want)
    k = np.searchsorted(ids, want[ok].astype(np.int64))
    k = np.clip(k, 0, len(ids) - 1)
    hit = ids[k] == want[ok].astype(np.int64)
    rows = np.nonzero(ok)[0][hit]
    tr = truth[k[hit]]
    for a in "xyz":
        log[rows, c[f"F_{a}"]] = tr[f"F_{a}"]
    log[rows, c["F_norm"]] = np.sqrt(tr["F_x"] ** 2 + tr["F_y"] ** 2 + tr["F_z"] ** 2)
    for i in range(1, 8):
        log[rows, c[f"q_true{i}"]] = tr[f"q{i}"]
    xd = np.stack([tr["xd_x"], tr["xd_y"], tr["xd_z"]], 1)
    u = log[rows][:, [c["u_x"], c["u_y"], c["u_z"]]]
    v = log[rows][:, [c["v_x"], c["v_y"], c["v_z"]]]
    log[rows, c["nu_true_u"]] = (u * xd).sum(1)
    log[rows, c["nu_true_v"]] = (v * xd).sum(1)
    return log


def metrics(log, truth, scenario):
    """hfvc run's metrics (src/sim/experiment.cpp), from the bridge's log and the server's truth.

    Times are the bridge's (t = 0 at the first readOnce of torque control); the person's timeline
    starts at the server's first torque-control step, within a cycle or two of it."""
    c = {n: i for i, n in enumerate(bridge.log_columns())}
    m = {}
    if log.shape[0] == 0 or truth is None:
        return m
    t = log[:, c["t"]]
    state = log[:, c["state"]]
    eng = np.nonzero(state == 1)[0]
    h = scenario.human_times
    eng_force = scenario.controller.supervisor.engage_force
    Fh = log[:, c["Fhat_norm"]]
    if eng.size:
        i_e = eng[0]
        above = Fh[: i_e + 1] > eng_force
        below = np.nonzero(~above)[0]
        i_cross = below[-1] + 1 if below.size else 0
        m["engage_delay"] = float(t[i_e] - t[i_cross])
        t_e = t[i_e]
        win = (t >= t_e + 1.0) & (t < h["t_extra_push"]) & np.isfinite(log[:, c["F_norm"]])
        m["window_samples"] = int(win.sum())
        if m["window_samples"] <= 10:  # as hfvc run: no window, no window metrics
            return _after_release(m, log, truth, scenario, c)
        m["disengaged_in_window"] = int(np.any(state[win] != 1))
        F, Fd = log[win, c["F_norm"]], log[win, c["F_d"]]
        m["rms_force_error"] = float(np.sqrt(np.mean((F - Fd) ** 2)))
        m["rms_estimate_error"] = float(np.sqrt(np.mean((Fh[win] - F) ** 2)))
        ev = np.hypot(log[win, c["nu_true_u"]] - log[win, c["nud_u"]], log[win, c["nu_true_v"]] - log[win, c["nud_v"]])
        m["rms_velocity_error"] = float(np.sqrt(np.mean(ev ** 2)))
        # the true contact path, in the plane of the mean estimated (u, v)
        tr_t = truth["t"]
        tw = (tr_t >= t_e + 1.0) & (tr_t < h["t_extra_push"])
        X = np.stack([truth["x_x"], truth["x_y"], truth["x_z"]], 1)[tw]
        u = log[win][:, [c["u_x"], c["u_y"], c["u_z"]]].sum(0)
        u /= np.linalg.norm(u)
        v = log[win][:, [c["v_x"], c["v_y"], c["v_z"]]].sum(0)
        v -= v.dot(u) * u
        v /= np.linalg.norm(v)
        U, W = X @ u, X @ v
        if scenario.reference_type == "constant":
            A = np.stack([np.ones_like(U), U], 1)
            b = np.linalg.lstsq(A, W, rcond=None)[0][1]
            nd = scenario.reference_nu_d
            m["path_slope"] = float(b)
            m["path_slope_expected"] = float(nd[1] / nd[0])
            m["path_slope_error"] = float(abs(b - nd[1] / nd[0]))
        else:
            A = np.stack([U, W, np.ones_like(U)], 1)
            D, E, Fc = np.linalg.lstsq(A, -(U ** 2 + W ** 2), rcond=None)[0]
            cu, cv = -D / 2, -E / 2
            radius = float(np.sqrt(max(cu * cu + cv * cv - Fc, 0.0)))
            ang = np.unwrap(np.arctan2(W - cv, U - cu))
            m["circle_radius"] = radius
            m["circle_radius_expected"] = scenario.reference_radius
            m["circle_radius_error"] = abs(radius - scenario.reference_radius)
            m["circle_laps"] = float(abs(ang[-1] - ang[0]) / (2 * np.pi)) if ang.size else 0.0
            m["circle_rms_deviation"] = float(np.sqrt(np.mean((np.hypot(U - cu, W - cv) - radius) ** 2)))
    return _after_release(m, log, truth, scenario, c)


def _after_release(m, log, truth, scenario, c):
    h = scenario.human_times
    # at rest after the release: the true contact speed stays below 5 mm/s (NaN if the run
    # ended before the release)
    speed = np.sqrt(truth["xd_x"] ** 2 + truth["xd_y"] ** 2 + truth["xd_z"] ** 2)
    after = truth["t"] >= h["t_release"]
    fast = np.nonzero(after & (speed >= 0.005))[0]
    if truth["t"][-1] < h["t_release"]:
        m["rest_time_after_release"] = float("nan")
    else:
        m["rest_time_after_release"] = float(truth["t"][fast[-1]] - h["t_release"]) if fast.size else 0.0
    # contact lost for good: the last time the true force was non-zero
    touching = np.nonzero(truth["touching"] > 0)[0]
    if touching.size:
        t_lost = float(truth["t"][touching[-1]])
        fast_after = np.nonzero((truth["t"] > t_lost) & (speed >= 0.005))[0]
        m["contact_lost_at"] = t_lost
        m["rest_after_contact_lost"] = float(truth["t"][fast_after[-1]] - t_lost) if fast_after.size else 0.0
    tau_J = log[:, c["tau_J1"]:c["tau_J1"] + 7]
    m["max_torque_ratio"] = float(np.nanmax(np.abs(tau_J) / bridge.FR3_TAU_MAX))
    cmd = log[:, c["tau1"]:c["tau1"] + 7]
    m["max_command_ratio"] = float(np.nanmax(np.abs(cmd) / bridge.FR3_TAU_MAX))
    m["max_true_force"] = float(np.nanmax(log[:, c["F_norm"]]))
    return m


def run(scenario_path, out, sets=None, kill_server_at=None, realtime="ignore", lockstep=False):
    """Returns (exit code, folder written, summary dict). lockstep: the simulator waits for the
    bridge's command to each state (hfvc.franka_sim --lockstep), so the machine's load cannot delay
    the commands."""
    import hfvc
    sets = dict(sets or {})
    scenario = hfvc.load(scenario_path, sets)
    bridge.check_fr3(scenario)
    hfvc.ResultDir(os.fspath(out)).close()  # refuse a folder that is not ours before anything runs
    with tempfile.TemporaryDirectory(prefix="hfvc-franka-") as tmp:
        truth_path = Path(tmp) / "truth.csv"
        with Server(scenario_path, sets, truth_path, lockstep=lockstep) as server:
            on_cycle = None
            if kill_server_at is not None:
                def on_cycle(t, _out, _server=server):
                    if t >= kill_server_at:
                        _server.kill()
            res = bridge.run_bridge(scenario, server.address, realtime, on_cycle=on_cycle)
        truth = read_truth(truth_path)
        log = merge_truth(res.log, truth)
        summ = bridge.summary(res, scenario, server.address, realtime)
        summ["lockstep"] = bool(lockstep)
        summ["metrics"] = metrics(log, truth, scenario)
        summ["server"] = server.lines[-20:]
        summ = bridge.json_safe(summ)
        files = {"log.npy": bridge.structured(log), "summary.json": json.dumps(summ, indent=2)}
        if truth_path.exists():
            files["truth.csv"] = truth_path.read_bytes()
        ok = res.status == "ok"
        where = bridge.save(os.fspath(out), files, failed=not ok)
    return (0 if ok else 1), where, summ


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hfvc.franka_experiment", description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("--out", required=True)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--kill-server-at", type=float, default=None, help="[s] kill the simulator then (failure test)")
    ap.add_argument("--lockstep", action="store_true",
                    help="the simulator waits for the bridge's command to each state (no wall-clock link)")
    args = ap.parse_args(argv)
    try:
        sets = bridge.parse_sets(args.set)
        code, where, summ = run(args.scenario, args.out, sets, args.kill_server_at, lockstep=args.lockstep)
    except (ValueError, bridge.BridgeError, RuntimeError) as e:
        print(f"hfvc-franka-experiment: {e}", file=sys.stderr)
        return 2
    if code:
        print(f"hfvc-franka-experiment: {summ['error']}\nthe log of the failed run is in {where}", file=sys.stderr)
    else:
        print(f"{summ['scenario']}: {summ['cycles']} cycles on the simulator; results in {where}")
    for k, v in sorted(summ.get("metrics", {}).items()):
        print(f"  {k} = {v:.6g}" if v is not None else f"  {k} = nan")
    ct, gp = summ["cycle_time"], summ["cycle_gap"]
    if ct:
        print(f"  bridge cycle (readOnce -> writeOnce): median {ct['median_us']:.0f} us, p99 {ct['p99_us']:.0f} us, "
              f"max {ct['max_us']:.0f} us; gap median {gp['median_us']:.0f} us, p99 {gp['p99_us']:.0f} us, max {gp['max_us']:.0f} us")
    return code


if __name__ == "__main__":
    sys.exit(main())
