"""The Franka bridge: hfvc's Pipeline on a Franka Research 3 through libfranka (pylibfranka).

    hfvc-franka SCENARIO.yaml --robot-ip IP --out DIR [--set key=value ...] [--realtime enforce|ignore]

Each 1 kHz cycle: readOnce -> Pipeline.update(q, dq, torque, ...) -> writeOnce(Torques). The robot
adds gravity itself (controller.robot_compensates_gravity: true). The torque signal is the one
the scenario names (controller.observer.torque): `measured` uses tau_J, the FR3's link-side
torque sensors (and, on franky-sim, the torque it applied); `commanded` uses the bridge's own last
command plus the gravity the robot adds (docs/robots.md#franka-results: it misses late commands). The contact point is the scenario's fixed
handle (franka.handle_link / handle_point, default human.link / human.point): there is no camera.

On any exit it writes DIR/log.npy (the columns of `hfvc run`'s log; the ground-truth columns are
NaN, the bridge never has them) and DIR/summary.json (exit status, stop reasons, timing). A run
that fails (a libfranka exception, a lost connection, repeated cycle overruns) exits non-zero
with the error, and keeps its log in a new folder DIR-failed-<time>, so an earlier result in DIR
is never replaced by a failed run. It never writes a non-finite torque or one beyond the FR3's
limits, and it ends torque control with motion_finished.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import socket
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# The FR3's joint limits (Franka's published values; models/fr3.urdf, docs/model.md#fr3).
FR3_Q_MIN = np.array([-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159])
FR3_Q_MAX = np.array([2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159])
FR3_TAU_MAX = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])

FR3_MAX_TORQUE_RATE = 1000.0  # [N m/s] libfranka's kMaxTorqueRate: a faster change is a reflex
FRANKA_PORT = 1337           # libfranka's command port
# pylibfranka's exception types (not subclasses of one another)
LIBFRANKA_EXCEPTIONS = ("FrankaException", "NetworkException", "ControlException", "CommandException",
                        "RealtimeException", "InvalidOperationException")


class BridgeError(RuntimeError):
    """A refused scenario or a failed run; the message says what and why."""


def check_fr3(scenario) -> None:
    """Refuses a scenario whose robot is not an FR3 (before connecting to anything)."""
    model = scenario.model
    if model.n != 7:
        raise BridgeError(f"robot.urdf: the scenario's robot has {model.n} joints; an FR3 has 7")
    lo, hi = np.asarray(model.position_lower), np.asarray(model.position_upper)
    for i in range(7):
        if abs(lo[i] - FR3_Q_MIN[i]) > 1e-3 or abs(hi[i] - FR3_Q_MAX[i]) > 1e-3:
            raise BridgeError(
                f"robot.urdf: not an FR3 model: joint {i + 1}'s limits [{lo[i]:.4f}, {hi[i]:.4f}] rad differ from "
                f"the FR3's [{FR3_Q_MIN[i]:.4f}, {FR3_Q_MAX[i]:.4f}] (use models/fr3.urdf)")
    if abs(scenario.dt - 1e-3) > 1e-9:
        raise BridgeError(f"dt: must be 0.001 s on a Franka (libfranka's 1 kHz cycle) (got {scenario.dt})")
    p = scenario.controller
    if not p.robot_compensates_gravity:
        raise BridgeError("controller.robot_compensates_gravity: must be true on a Franka (the robot adds g(q))")


BRIDGE_COLUMNS = [f"tau_J{i}" for i in range(1, 8)] + ["message_id", "cycle_time", "gap"]


def log_columns():
    """The log's columns: hfvc run's, in its order (hfvc.log_column_names), then the bridge's own."""
    import hfvc
    return list(hfvc.log_column_names(7)) + BRIDGE_COLUMNS


@dataclass
class BridgeResult:
    rows: int = 0
    status: str = "running"
    error: str = ""
    stop_reasons: list = field(default_factory=list)
    cycle_time: list = field(default_factory=list)  # [s], readOnce returned -> writeOnce called
    gap: list = field(default_factory=list)         # [s], between successive readOnce returns
    log: np.ndarray | None = None


def _timing(values):
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return {}
    return {"median_us": float(np.median(a) * 1e6), "p99_us": float(np.percentile(a, 99) * 1e6),
            "max_us": float(a.max() * 1e6), "samples": int(a.size)}


def probe(robot_ip: str, timeout: float = 3.0) -> str:
    """An empty string if something accepts TCP connections at robot_ip:1337 within timeout, else why not."""
    try:
        with socket.create_connection((robot_ip, FRANKA_PORT), timeout=timeout):
            return ""
    except ConnectionRefusedError:
        return f"nothing is listening at {robot_ip}:{FRANKA_PORT} (connection refused): is the robot (or the simulator) on?"
    except socket.timeout:
        return f"no answer from {robot_ip}:{FRANKA_PORT} within {timeout:.0f} s: wrong address, or the robot is off"
    except OSError as e:
        return f"cannot reach {robot_ip}:{FRANKA_PORT}: {e}"


class _Stop:
    """SIGINT / SIGTERM during the loop: finish the motion cleanly at the next cycle."""

    def __init__(self):
        self.signal = None
        self.old = {}

    def __enter__(self):
        if threading_main():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self.old[sig] = signal.signal(sig, self._handler)
        return self

    def _handler(self, signum, _frame):
        self.signal = signal.Signals(signum).name

    def __exit__(self, *exc):
        for sig, h in self.old.items():
            signal.signal(sig, h)


def threading_main() -> bool:
    import threading
    return threading.current_thread() is threading.main_thread()


def run_bridge(scenario, robot_ip: str, realtime: str = "enforce", franka=None, on_cycle=None,
               probe_first: bool = True) -> BridgeResult:
    """Connects, runs the scenario's duration (+ franka.settle_time holding), ends torque control.

    Raises BridgeError for a refused scenario (before connecting). Every other failure is
    returned in BridgeResult.status / error, with the log so far: connect_failed, interrupted
    (SIGINT / SIGTERM: the motion is finished cleanly), overrun, libfranka_error, bridge_error."""
    import hfvc
    franka = franka or __import__("pylibfranka")
    check_fr3(scenario)
    fp = scenario.franka
    handle_link, handle_point = int(fp["handle_link"]), np.asarray(fp["handle_point"], dtype=float)
    columns = log_columns()
    col = {c: i for i, c in enumerate(columns)}
    codes = hfvc.enum_names()
    dt = scenario.dt
    total = scenario.duration + fp["settle_time"]
    rows = int(math.ceil(total / dt)) + 2000  # slack for a slow start; the loop stops at the end
    log = np.full((rows, len(columns)), np.nan)
    res = BridgeResult(log=log)
    pipe = hfvc.Pipeline(scenario=scenario)
    F_d = scenario.reference_F_d
    use_robot_gravity = scenario.controller.observer.use_robot_gravity
    max_step = FR3_MAX_TORQUE_RATE * dt * 0.9  # [N m] per cycle, with a margin
    zeros7 = np.zeros(7)
    k = 0

    why = probe(robot_ip) if probe_first else ""
    if why:
        res.status, res.error = "connect_failed", f"cannot connect to the robot at {robot_ip}: {why}"
        res.log = log[:0]
        return res
    rt = franka.RealtimeConfig.kEnforce if realtime == "enforce" else franka.RealtimeConfig.kIgnore
    try:
        robot = franka.Robot(robot_ip, rt)
    except Exception as e:  # NetworkException, IncompatibleVersionException, RealtimeException
        res.status, res.error = "connect_failed", f"cannot connect to the robot at {robot_ip}: {type(e).__name__}: {e}"
        res.log = log[:0]
        return res
    ctl = None
    with _Stop() as stop:
        try:
            robot.set_collision_behavior([fp["collision_torque"]] * 7, [fp["collision_torque"]] * 7,
                                         [fp["collision_force"]] * 6, [fp["collision_force"]] * 6)
            model = robot.load_model() if use_robot_gravity else None
            ctl = robot.start_torque_control()
            t, t_engage, overruns = 0.0, float("nan"), 0
            finished = False
            last_read = None
            tau_sent = None
            while not finished:
                state, duration = ctl.readOnce()
                now = time.perf_counter()
                if last_read is not None:
                    res.gap.append(now - last_read)
                last_read = now
                t += duration.to_sec() if k > 0 else 0.0
                q, dq, tau_J = np.asarray(state.q), np.asarray(state.dq), np.asarray(state.tau_J)
                g = np.asarray(model.gravity(state)) if model is not None else zeros7
                # nu_d timed from the first engagement, as hfvc run does (src/sim/experiment.cpp)
                nu_d, dnu_d = scenario.reference_at(t, t_engage)
                out = pipe.update(q, dq, tau_J, g, contact_link=handle_link, contact_point=handle_point,
                                  contact_age=0.0, F_d=F_d, nu_d=nu_d, dnu_d=dnu_d)
                if out.mode == "engaged" and math.isnan(t_engage):
                    t_engage = t
                if out.mode_changed and out.mode in ("stopping", "fault"):
                    res.stop_reasons.append({"t": t, "mode": out.mode, "reason": out.stop_reason})
                tau = np.asarray(out.tau)
                if not np.all(np.isfinite(tau)):  # the pipeline guarantees finite torques; never send one
                    tau = zeros7 if tau_sent is None else tau_sent
                tau = np.clip(tau, -FR3_TAU_MAX, FR3_TAU_MAX)
                if tau_sent is not None:  # libfranka's torque-rate limit (a faster change is a reflex)
                    tau = tau_sent + np.clip(tau - tau_sent, -max_step, max_step)
                tau_sent = tau
                finished = t >= total or stop.signal is not None
                cmd = franka.Torques(tau.tolist())
                if finished:
                    cmd.motion_finished = True
                cycle = time.perf_counter() - now
                ctl.writeOnce(cmd)
                res.cycle_time.append(cycle)
                overruns = overruns + 1 if cycle > fp["max_cycle_time"] else 0
                if k < rows:
                    _log_row(log[k], col, codes, t, out, q, dq, tau, tau_J,
                             nu_d if out.mode == "engaged" else zeros7[:2], state, cycle,
                             res.gap[-1] if res.gap else float("nan"))
                    k += 1
                if on_cycle is not None:
                    on_cycle(t, out)
                if overruns >= fp["max_overruns"] and not finished:
                    cmd = franka.Torques(tau.tolist())
                    cmd.motion_finished = True
                    ctl.readOnce()
                    ctl.writeOnce(cmd)
                    raise BridgeError(
                        f"the bridge's cycle overran franka.max_cycle_time = {fp['max_cycle_time'] * 1e6:.0f} us "
                        f"{overruns} times in a row (last {cycle * 1e6:.0f} us): stopped")
            if stop.signal is not None:
                res.status, res.error = "interrupted", f"{stop.signal}: torque control ended cleanly at t = {t:.3f} s"
            else:
                res.status = "ok"
        except BridgeError as e:
            res.status, res.error = "overrun", str(e)
        except Exception as e:
            name = type(e).__name__
            libfranka = tuple(getattr(franka, x) for x in LIBFRANKA_EXCEPTIONS if hasattr(franka, x))
            res.status = "libfranka_error" if isinstance(e, libfranka) else "bridge_error"
            res.error = f"{name}: {e}"
            if name == "ControlException":
                res.error += " (a reflex: clear it with the robot's automatic error recovery before the next run)"
            try:
                robot.stop()
            except Exception:
                pass
        finally:
            res.rows = k
            res.log = log[:k]
    return res


def _log_row(row, col, codes, t, out, q, dq, tau, tau_J, nu_d, state, cycle, gap):
    row[col["t"]] = t
    row[col["state"]] = codes["mode"].index(out.mode)
    row[col["q1"]:col["q1"] + 7] = q
    row[col["dq1"]:col["dq1"] + 7] = dq
    row[col["tau1"]:col["tau1"] + 7] = tau
    row[col["r1"]:col["r1"] + 7] = out.residual
    F = out.F_hat
    row[col["Fhat_x"]:col["Fhat_x"] + 3] = F
    row[col["xc_x"]:col["xc_x"] + 3] = out.x_c
    R = np.asarray(out.R)
    row[col["u_x"]:col["u_x"] + 3] = R[:, 0]
    row[col["v_x"]:col["v_x"] + 3] = R[:, 1]
    row[col["w_x"]:col["w_x"] + 3] = R[:, 2]
    row[col["nu_u"]:col["nu_u"] + 2] = out.nu
    row[col["nud_u"]:col["nud_u"] + 2] = nu_d
    row[col["Fhat_norm"]] = float(np.linalg.norm(F))
    row[col["F_d"]] = out.F_d
    row[col["xc_dot_x"]:col["xc_dot_x"] + 3] = out.xdot_c
    row[col["rank"]] = out.rank
    row[col["sigma_min"]] = float(np.min(out.sigma))
    row[col["contact_valid"]] = float(out.contact_available)
    row[col["contact_link"]] = out.contact_link
    row[col["frame_status"]] = codes["frame_status"].index(out.frame_status)
    row[col["saturated"]] = float(out.torque_saturated)
    row[col["tau_ratio"]] = float(np.max(np.abs(tau_J) / FR3_TAU_MAX))  # the applied torque (with gravity)
    row[col["q_margin"]] = out.joint_margin  # of the measured q (hfvc run: the true q)
    row[col["stop_reason"]] = codes["stop_reason"].index(out.stop_reason)
    row[col["engage_blocker"]] = codes["engage_blocker"].index(out.engage_blocker)
    row[col["F_d_capped"]] = float(out.F_d_capped)
    row[col["K_hat"]] = out.K_hat
    row[col["k_f_scale"]] = out.k_f_scale
    row[col["tau_J1"]:col["tau_J1"] + 7] = tau_J
    row[col["message_id"]] = round(state.time.to_sec() * 1e3)
    row[col["cycle_time"]] = cycle
    row[col["gap"]] = gap


def structured(log: np.ndarray) -> np.ndarray:
    """The log as the NumPy structured array hfvc run writes (one float64 field per column)."""
    names = log_columns()
    a = np.zeros(log.shape[0], dtype=[(n, "<f8") for n in names])
    for i, n in enumerate(names):
        a[n] = log[:, i]
    return a


def summary(res: BridgeResult, scenario, robot_ip: str, realtime: str) -> dict:
    # robot_urdf and duration_s as hfvc run writes them: `hfvc render DIR` replays the log with them
    return json_safe({"scenario": scenario.name, "robot_urdf": scenario.urdf, "duration_s": scenario.duration,
            "robot_ip": robot_ip, "realtime": realtime, "status": res.status,
            "error": res.error, "cycles": res.rows, "stops": res.stop_reasons,
            "cycle_time": _timing(res.cycle_time), "cycle_gap": _timing(res.gap)})


def write_result(out_dir: str, files: dict) -> str:
    """Writes {name: bytes or ndarray} as an hfvc result folder (atomic; never replaces what
    hfvc did not write). Returns the folder written."""
    import hfvc
    d = hfvc.ResultDir(os.fspath(out_dir))
    try:
        for name, content in files.items():
            p = Path(d.staging) / name
            if isinstance(content, np.ndarray):
                np.save(p, content)
            else:
                p.write_bytes(content if isinstance(content, bytes) else content.encode())
        d.commit()
        return d.target
    finally:
        d.close()


def failed_dir(out_dir: str) -> str:
    """A new folder beside DIR for a failed run's log (never an existing one)."""
    p = Path(os.fspath(out_dir)).resolve()
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for i in range(1000):
        q = p.with_name(f"{p.name}-failed-{stamp}" + (f"-{i}" if i else ""))
        if not q.exists():
            return str(q)
    raise BridgeError(f"--out {out_dir}: no free name for the failed run's folder")


def json_safe(x):
    """NaN and infinities as null (JSON has neither)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    return x


def save(out_dir: str, files: dict, failed: bool) -> str:
    """write_result, falling back to a new folder if DIR cannot take it: the log is never lost."""
    target = failed_dir(out_dir) if failed else out_dir
    try:
        return write_result(target, files)
    except (ValueError, OSError) as e:
        fallback = failed_dir(out_dir)
        print(f"hfvc-franka: cannot write {target} ({e}); writing {fallback} instead", file=sys.stderr)
        return write_result(fallback, files)


def parse_sets(items):
    sets = {}
    for kv in items:
        if "=" not in kv:
            raise BridgeError(f"--set {kv}: expected KEY=VALUE")
        k, v = kv.split("=", 1)
        sets[k] = v
    return sets


def real_robot_warnings(scenario, realtime: str):
    """What a scenario tuned for the simulator does wrong on a real FR3 (printed, not refused)."""
    if realtime != "enforce":
        return []
    o, w = scenario.controller.observer, []
    if o.torque == "commanded":
        w.append("controller.observer.torque is commanded: on a real FR3 use measured (tau_J, the link-side sensors)")
    if np.any(np.asarray(o.friction.coulomb) > 0) or scenario.controller.compensate_friction:
        w.append("a friction model is set (identified on franky-sim?): a real FR3's tau_J excludes its friction")
    if np.any(np.asarray(scenario.armature) > 0):
        w.append("robot.armature is not 0: a real FR3's link-side torque control hides its rotors")
    return w


def main(argv=None) -> int:
    import hfvc
    ap = argparse.ArgumentParser(prog="hfvc-franka", description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("--robot-ip", required=True, help="the robot's (or the simulator's) address")
    ap.add_argument("--out", required=True, help="output folder (an earlier hfvc result there is replaced)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--realtime", choices=["enforce", "ignore"], default="enforce",
                    help="libfranka's RealtimeConfig: enforce (a real FR3, PREEMPT_RT kernel) or ignore (a simulator)")
    args = ap.parse_args(argv)
    try:
        sets = parse_sets(args.set)
        scenario = hfvc.load(args.scenario, sets)
        check_fr3(scenario)
        hfvc.ResultDir(os.fspath(args.out)).close()  # refuse a folder that is not ours before moving the robot
    except (ValueError, BridgeError) as e:
        print(f"hfvc-franka: {e}", file=sys.stderr)
        return 2
    for w in real_robot_warnings(scenario, args.realtime):
        print(f"hfvc-franka: warning: {w}", file=sys.stderr)
    res = run_bridge(scenario, args.robot_ip, args.realtime)
    if res.status == "connect_failed":
        print(f"hfvc-franka: {res.error}", file=sys.stderr)
        return 3
    files = {"log.npy": structured(res.log),
             "summary.json": json.dumps(summary(res, scenario, args.robot_ip, args.realtime), indent=2)}
    ok = res.status == "ok"
    where = save(args.out, files, failed=not ok)
    if ok:
        print(f"hfvc-franka: {scenario.name}: {res.rows} cycles; results in {where}")
        return 0
    print(f"hfvc-franka: {res.error}\nhfvc-franka: the log of the failed run is in {where}", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
