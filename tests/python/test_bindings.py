"""The Python bindings against the C++ library (run by ctest: pytest_bindings).

- A Python run of experiment 1 gives the same summary metrics as `hfvc run`, to 1e-9.
- The estimator and the task frame called from Python give the pipeline's own (C++) results.
- Bad input raises ValueError naming what is wrong.
"""
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import hfvc

ROOT = Path(__file__).resolve().parents[2]
CLI = os.environ.get("HFVC_CLI", str(ROOT / "build" / "hfvc"))
EXP1 = ROOT / "experiments" / "exp1_link6_line.yaml"
Q0 = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])


def test_python_run_of_experiment_1_matches_the_cli(tmp_path):
    out = tmp_path / "exp1"
    subprocess.run([CLI, "run", str(EXP1), "--out", str(out), "--no-plots"], check=True, stdout=subprocess.DEVNULL)
    cli = json.loads((out / "summary.json").read_text())["metrics"]
    py = hfvc.run(EXP1)
    assert set(cli) == set(py["metrics"])
    for key, m in cli.items():
        # summary.json carries 10 significant digits
        assert py["metrics"][key] == pytest.approx(m["value"], rel=1e-9, abs=1e-12), key
    log = py["log"]
    assert len(log["t"]) == 9501 and all(len(v) == 9501 for v in log.values())
    assert hfvc.MODES[int(log["state"][5000])] == "engaged"


def test_estimator_and_frame_from_python_equal_the_pipelines():
    model = hfvc.RobotModel.from_urdf(str(ROOT / "models" / "lwr4.urdf"))
    pipe = hfvc.Pipeline(model)
    data = hfvc.RobotData(model)
    est = hfvc.ForceEstimator(model.n)
    frame = hfvc.TaskFrame()
    link, point = 6, np.array([0.0, -0.065, 0.04])
    push = np.array([3.0, 12.0, -2.0])
    zero = np.zeros(7)
    hfvc.compute_dynamics(model, data, Q0, zero)
    hfvc.compute_contact_kinematics(model, data, link, point)
    g, J = data.g, data.J_c
    compared = 0
    for k in range(800):
        pushed = k >= 300
        tau = g - J.T @ push if pushed else g
        out = pipe.update(Q0, zero, tau, g, contact_link=link, contact_point=point if pushed else None)
        status, R = frame.update(out["F_hat"])
        np.testing.assert_array_equal(R, out["R"])
        assert status == out["frame_status"]
        if pushed:
            hfvc.compute_dynamics(model, data, Q0, zero)
            hfvc.compute_contact_kinematics(model, data, link, point)
            e = est.estimate(data.J_c, out["residual"])
            np.testing.assert_allclose(e["F"], out["F_hat"], rtol=0, atol=1e-12)
            np.testing.assert_allclose(e["sigma"], out["sigma"], rtol=0, atol=1e-15)
            compared += 1
    assert out["mode"] == "engaged"
    assert np.linalg.norm(out["F_hat"] - push) < 0.01 * np.linalg.norm(push)
    assert compared == 500


def test_bad_input_raises_value_error_naming_it():
    with pytest.raises(ValueError, match=r"^controller\.control\.k_f: must be in"):
        hfvc.load(EXP1, {"controller.control.k_f": "-1"})
    with pytest.raises(ValueError, match=r"^controller\.control\.k_ff: unknown key"):
        hfvc.load(EXP1, {"controller.control.k_ff": "1"})
    model = hfvc.RobotModel.from_urdf(str(ROOT / "models" / "lwr4.urdf"))
    pipe = hfvc.Pipeline(model)
    with pytest.raises(ValueError, match=r"^q: expected shape \(7,\) \(got \(6,\)\)"):
        pipe.update(np.zeros(6), np.zeros(7), np.zeros(7), np.zeros(7))
    with pytest.raises(ValueError, match=r"^link: must be in \[1, 7\]"):
        hfvc.compute_contact_kinematics(model, hfvc.RobotData(model), 9, np.zeros(3))
    # a NaN is not an exception: the pipeline goes to its fault state, with a zero torque
    out = pipe.update(np.full(7, np.nan), np.zeros(7), np.zeros(7), np.zeros(7))
    assert out["mode"] == "fault" and not np.any(out["tau"])


def test_the_stages_compose_into_the_pipelines_chain():
    """Observer -> estimator -> frame -> controller from Python, on the model at rest with a push:
    the residual converges to J_c^T F, the estimate to F, and the controller gives a finite torque;
    the supervisor engages above 5 N."""
    model = hfvc.RobotModel.from_urdf(str(ROOT / "models" / "lwr4.urdf"))
    data = hfvc.RobotData(model)
    zero = np.zeros(7)
    hfvc.compute_dynamics(model, data, Q0, zero)
    hfvc.compute_contact_kinematics(model, data, 6, np.array([0.0, -0.065, 0.04]))
    push = np.array([0.0, 12.0, 0.0])
    obs = hfvc.ResidualObserver(7, np.full(7, 50.0))
    for _ in range(600):  # 0.6 s at 50/s: e^-30
        r = obs.update(data.p, data.g - data.J_c.T @ push, data.CTdq - data.g)
    np.testing.assert_allclose(r, data.J_c.T @ push, atol=1e-9)  # the external torque J_c^T F
    F = hfvc.ForceEstimator(7).estimate(data.J_c, r)["F"]
    np.testing.assert_allclose(F, push, atol=1e-8)
    status, R = hfvc.TaskFrame().update(F)
    np.testing.assert_allclose(R[:, 2], push / np.linalg.norm(push), atol=1e-12)
    ctrl = hfvc.HybridController(7, hfvc.load(EXP1))
    ctrl.reset(Q0)
    tau = ctrl.compute(data, Q0, zero, R, F, 15.0, np.zeros(2), np.zeros(2))
    assert tau is not None and np.all(np.isfinite(tau))
    sup = hfvc.Supervisor()
    modes = [sup.step(force=12.0)[0] for _ in range(5)]
    assert modes[-1] == "engaged"
