"""The Franka bridge against franky-sim, a libfranka-protocol FR3 simulator we did not write.

Each closed-loop test starts the simulator as a subprocess on a loopback address
(hfvc.franka_experiment.Server, always killed, also when the test fails), runs the bridge over
libfranka against it, and checks the bridge's log against the server's ground truth. The runs
are shortened versions of experiments/fr3_*.yaml (the main job runs the full ones).
Bounds (issue 14): looser than on our own plant, because the link adds jitter.
"""
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import hfvc
from hfvc import franka as bridge
from hfvc import franka_experiment as fx

ROOT = Path(__file__).resolve().parents[2]
LINE = ROOT / "experiments" / "fr3_link6_line.yaml"
# 5 s instead of 9.5: engaged from ~0.9 s, the metrics' window 1.9-3.5 s, the release at 4.0 s
SHORT = {"duration": "5.0", "human.t_extra_push": "3.5", "human.t_release": "4.0"}


def run(tmp_path, name, sets, **kw):
    code, where, summ = fx.run(LINE, tmp_path / name, {**SHORT, **sets}, lockstep=True, **kw)
    return code, Path(where), summ


# The simulator runs in lockstep (hfvc.franka_sim --lockstep): it waits for the bridge's command to
# each state before its next physics step, so each step applies the command to the state before it,
# however loaded the machine is. On the wall-clock link, a loaded 2-core machine decided these
# tests: in a CI run on 2026-12-18 the link ran at a median 1.5-1.8 ms per cycle, the simulator kept
# stale commands, and 3 of 3 runs of the line stopped on over_force. The bridge's own deadline
# (franka.max_cycle_time, 5 overruns in a row) still applies in lockstep. An `overrun` stop is the
# machine's verdict, not the law's, so such a run is run again, up to RUNS runs in all; the last
# run is kept, whatever it shows, and every run is printed.
RUNS = 3


def run_again_if_overrun(tmp_path, name, sets, **kw):
    """run(), and again in tmp_path/again-<k> while the bridge stopped on its cycle deadline, at most
    RUNS runs in all; the last run is kept."""
    code, where, s = run(tmp_path, name, sets, **kw)
    print(json.dumps(s.get("metrics"), indent=1), s.get("stops"), s.get("cycle_time"), s.get("cycle_gap"))
    for k in range(1, RUNS):
        if s.get("status") != "overrun":
            break
        print("the bridge overran its cycle deadline:", s.get("error"), "; again")
        again = tmp_path / f"again-{k}"
        again.mkdir()
        code, where, s = run(again, name, sets, **kw)
        print(json.dumps(s.get("metrics"), indent=1), s.get("stops"), s.get("cycle_time"), s.get("cycle_gap"))
    return code, where, s


@pytest.fixture(scope="module")
def line_run(tmp_path_factory):
    return run_again_if_overrun(tmp_path_factory.mktemp("line"), "out", {})


def test_the_line_on_the_simulated_fr3_meets_its_bounds(line_run):
    code, where, s = line_run
    m = s["metrics"]
    print(json.dumps(m, indent=1), s["cycle_time"], s["cycle_gap"])
    assert code == 0 and s["status"] == "ok", s["error"]
    assert m["engage_delay"] <= 0.020
    assert m["disengaged_in_window"] == 0
    assert m["window_samples"] >= 1000
    assert m["rms_force_error"] <= 2.0
    assert m["rms_estimate_error"] <= 2.0
    assert m["rms_velocity_error"] <= 0.005
    assert abs(m["path_slope"] - 2.0) <= 0.2
    assert m["rest_time_after_release"] <= 0.5
    # the torque the robot applied (tau_J: the command + its gravity) and the bridge's command
    assert m["max_torque_ratio"] <= 1.0 and m["max_command_ratio"] <= 1.0


def test_the_run_folder_holds_the_log_the_truth_and_the_summary(line_run):
    _, where, s = line_run
    assert sorted(p.name for p in where.iterdir()) == [".hfvc-result", "log.npy", "summary.json", "truth.csv"]
    log = np.load(where / "log.npy")
    assert {"t", "state", "q1", "tau7", "r7", "Fhat_norm", "F_norm", "xc_x", "K_hat"} <= set(log.dtype.names)
    tau = np.stack([log[f"tau{i}"] for i in range(1, 8)], 1)
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= bridge.FR3_TAU_MAX)
    # every cycle found its ground truth by libfranka's message id
    assert np.isfinite(log["F_norm"][10:]).mean() > 0.99


def test_in_lockstep_every_step_applies_the_command_to_the_state_before_it(line_run):
    # the simulator's truth: the command applied in each step answered the state sent just before
    # it (on the wall-clock link a late command leaves an older one applied). Lockstep starts at
    # the bridge's first command; the last rows are after its finish command, which is not kept.
    # How many states libfranka reads before that command depends on the machine's load (20 in a
    # CI run on 2026-12-22), so the bound is the property the other tests rely on: lockstep has
    # begun before the hand touches (human.t_approach, 0.3 s after torque control begins).
    _, where, s = line_run
    tr = np.genfromtxt(where / "truth.csv", delimiter=",", names=True)
    on_time = tr["command_id"] == tr["message_id"] - 1
    first = int(np.argmax(on_time))
    touch = int(np.argmax(tr["touching"] > 0))
    assert on_time.any() and tr["touching"].any() and first < touch, (first, touch)
    late = np.nonzero(~on_time[first:-2])[0]
    assert late.size == 0, (late[:10] + first, tr["message_id"][first + late[:10]], tr["command_id"][first + late[:10]])
    # and the bridge read every state from then on, in order
    ids = np.load(where / "log.npy")["message_id"]
    ids = ids[ids >= tr["message_id"][first]]
    assert ids.size > 4000 and np.all(np.diff(ids) == 1), np.unique(np.diff(ids), return_counts=True)


def test_the_arm_stops_after_a_withdrawal_while_friction_holds_the_estimate_up(tmp_path):
    # No friction model in the residual: franky-sim's joint friction biases |F_hat| by ~4 N.
    # The hand withdraws slowly (1 s): |F_hat| stays above the release level, and the force
    # loop pushes on into nothing. The force-answer check must stop it.
    sets = {"controller.observer.friction.coulomb": "0", "controller.observer.friction.viscous": "0",
            "human.release_time": "1.0"}
    code, where, s = run_again_if_overrun(tmp_path, "bias", sets)
    m = s["metrics"]
    assert code == 0, s["error"]
    assert m["rest_after_contact_lost"] <= 0.5
    # |F_hat| stayed above the release level: the force-answer check stopped it, not the release test
    assert s["stops"] and s["stops"][0]["reason"] == "no_answer"


def test_a_server_killed_mid_run_gives_a_clear_error_and_keeps_the_log(tmp_path):
    code, where, s = run_again_if_overrun(tmp_path, "killed", {}, kill_server_at=2.0)
    assert code == 1 and s["status"] == "libfranka_error"
    assert "NetworkException" in s["error"] or "Timeout" in s["error"] or "Exception" in s["error"]
    assert where.name.startswith("killed-failed-") and (where / "log.npy").exists()
    log = np.load(where / "log.npy")
    assert log["t"][-1] >= 1.9
    assert not (where.parent / "killed").exists()  # the run's own folder is not written by a failed run


def test_no_server_at_the_address_is_a_clear_error_within_seconds(tmp_path):
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-m", "hfvc.franka", str(LINE), "--robot-ip", "127.213.0.1",
                        "--out", str(tmp_path / "x"), "--realtime", "ignore"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 3, p.stderr
    assert "cannot connect to the robot at 127.213.0.1" in p.stderr
    assert time.monotonic() - t0 < 10
    assert not (tmp_path / "x").exists()


LWR4 = {"robot.urdf": "models/lwr4.urdf", "robot.q0": "[0,-0.2,0,1.8,0,-0.6,0]", "robot.armature": "0",
        "human.point": "[0.0,-0.065,0.039]", "franka.handle_link": "0"}


@pytest.mark.parametrize("sets, message", [
    (LWR4, "not an FR3 model"),
    ({"controller.robot_compensates_gravity": "false"}, "robot_compensates_gravity"),
])
def test_a_scenario_for_another_robot_is_refused_before_connecting(tmp_path, sets, message):
    class NoRobot:  # connecting would be a test failure
        class RealtimeConfig:
            kEnforce = kIgnore = 0

        def Robot(*a, **k):
            raise AssertionError("connected")

    with pytest.raises(bridge.BridgeError, match=message):
        bridge.run_bridge(hfvc.load(LINE, sets), "127.0.0.1", "ignore", franka=NoRobot)
    args = [a for k, v in sets.items() for a in ("--set", f"{k}={v}")]
    p = subprocess.run([sys.executable, "-m", "hfvc.franka", str(LINE), "--robot-ip", "127.0.0.1", "--out",
                        str(tmp_path / "o"), *args], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and message in p.stderr, p.stderr
    assert not (tmp_path / "o").exists()


def test_the_bridge_refuses_an_output_folder_that_is_not_ours_before_connecting(tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("keep me")
    p = subprocess.run([sys.executable, "-m", "hfvc.franka", str(LINE), "--robot-ip", "127.213.0.1", "--out",
                        str(tmp_path / "mine")], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "mine" in p.stderr
    assert (tmp_path / "mine" / "thesis.tex").read_text() == "keep me"
