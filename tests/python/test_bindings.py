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
    pipe = hfvc.Pipeline(model, dt=1e-3)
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
        status, R = frame.update(out.F_hat)
        np.testing.assert_array_equal(R, out.R)
        assert status == out.frame_status
        if pushed:
            hfvc.compute_dynamics(model, data, Q0, zero)
            hfvc.compute_contact_kinematics(model, data, link, point)
            e = est.estimate(data.J_c, out.residual)
            np.testing.assert_allclose(e["F"], out.F_hat, rtol=0, atol=1e-12)
            np.testing.assert_allclose(e["sigma"], out.sigma, rtol=0, atol=1e-15)
            compared += 1
    assert out.mode == "engaged"
    assert np.linalg.norm(out.F_hat - push) < 0.01 * np.linalg.norm(push)
    assert compared == 500


def test_bad_input_raises_value_error_naming_it(tmp_path):
    with pytest.raises(ValueError, match=r"^controller\.control\.k_f: must be a finite number in \(0, 1000\] m/\(s\^2 N\) \(got -1\)"):
        hfvc.load(EXP1, {"controller.control.k_f": "-1"})
    with pytest.raises(ValueError, match=r"^controller\.control\.k_ff: unknown key"):
        hfvc.load(EXP1, {"controller.control.k_ff": "1"})
    # a mass urdfdom cannot read (it goes on with zero mass) is refused, naming it
    bad_urdf = tmp_path / "nan_mass.urdf"
    bad_urdf.write_text((ROOT / "models" / "lwr4.urdf").read_text().replace('<mass value="2.7"/>', '<mass value="nan"/>', 1))
    with pytest.raises(ValueError, match=r"^robot model: URDF .*nan_mass\.urdf': Inertial: mass \[nan\] is not a float.*link1"):
        hfvc.RobotModel.from_urdf(str(bad_urdf))
    model = hfvc.RobotModel.from_urdf(str(ROOT / "models" / "lwr4.urdf"))
    pipe = hfvc.Pipeline(model, dt=1e-3)
    with pytest.raises(ValueError, match=r"^q: expected shape \(7,\) \(got \(6,\)\)"):
        pipe.update(np.zeros(6), np.zeros(7), np.zeros(7), np.zeros(7))
    with pytest.raises(ValueError, match=r"^link: must be in \[1, 7\]"):
        hfvc.compute_contact_kinematics(model, hfvc.RobotData(model), 9, np.zeros(3))
    # the call order: the contact kinematics reads the state compute_dynamics left
    fresh = hfvc.RobotData(model)
    with pytest.raises(ValueError, match=r"^compute_contact_kinematics: call compute_dynamics\(model, data, q, dq\) first"):
        hfvc.compute_contact_kinematics(model, fresh, 6, np.array([0.0, -0.065, 0.04]))
    # a finite but absurd velocity overflows the dynamics: an error, not NaNs in data
    with pytest.raises(ValueError, match=r"^compute_dynamics: the dynamics overflow at this state \(max \|q\| = .* max \|dq\| = 1e\+155 rad/s\)"):
        hfvc.compute_dynamics(model, fresh, Q0, np.full(7, 1e155))
    with pytest.raises(ValueError, match=r"^compute_contact_kinematics: call compute_dynamics"):
        hfvc.compute_contact_kinematics(model, fresh, 6, np.array([0.0, -0.065, 0.04]))
    # (straight up, the same velocity gives finite joint terms, but the point's acceleration overflows)
    hfvc.compute_dynamics(model, fresh, np.zeros(7), np.full(7, 1e155))
    with pytest.raises(ValueError, match=r"^compute_contact_kinematics: the point's velocity or acceleration overflows"):
        hfvc.compute_contact_kinematics(model, fresh, 6, np.array([0.0, -0.065, 0.04]))
    # a NaN is not an exception: the pipeline goes to its fault state, with a zero torque
    out = pipe.update(np.full(7, np.nan), np.zeros(7), np.zeros(7), np.zeros(7))
    assert out.mode == "fault" and not np.any(out.tau)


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
    op = hfvc.ResidualObserverParams()
    op.gain, op.tare_time = np.full(7, 50.0), 0.0  # pushed from the start: no start-up tare
    obs = hfvc.ResidualObserver(7, params=op, dt=1e-3)
    for _ in range(600):  # 0.6 s at 50/s: e^-30
        r = obs.update(data.p, data.g - data.J_c.T @ push, data.CTdq - data.g)
    np.testing.assert_allclose(r, data.J_c.T @ push, atol=1e-9)  # the external torque J_c^T F
    F = hfvc.ForceEstimator(7).estimate(data.J_c, r)["F"]
    np.testing.assert_allclose(F, push, atol=1e-8)
    status, R = hfvc.TaskFrame().update(F)
    np.testing.assert_allclose(R[:, 2], push / np.linalg.norm(push), atol=1e-12)
    ctrl = hfvc.HybridController(7, scenario=hfvc.load(EXP1))
    ctrl.reset(Q0)
    tau = ctrl.compute(data, Q0, zero, R, F, 15.0, np.zeros(2), np.zeros(2))
    assert tau is not None and np.all(np.isfinite(tau))
    sup = hfvc.Supervisor(dt=1e-3)
    modes = [sup.step(force=12.0)[0] for _ in range(5)]
    assert modes[-1] == "engaged"


def _value(text):
    """A default as `hfvc params` prints it: a number, a list, true/false or a name."""
    if text in ("true", "false"):
        return text == "true"
    try:
        return float(text)
    except ValueError:
        pass
    if text.startswith("["):
        return np.array([float(x) for x in text.strip("[]").split(",")])
    return text


def _same(a, b):
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    a, b = np.atleast_1d(np.asarray(a, dtype=float)), np.atleast_1d(np.asarray(b, dtype=float))
    return a.shape == b.shape and np.array_equal(a, b) or (b.size == 1 and np.all(a == b[0]))


def test_params_everywhere(tmp_path):
    """Every controller default is the same in C++ (PipelineParams.defaults), in a loaded YAML
    scenario that sets nothing, in `hfvc params` (the CLI) and in scenario_params() (Python)."""
    cpp = hfvc.PipelineParams.defaults(7).to_dict()
    minimal = tmp_path / "minimal.yaml"
    minimal.write_text("name: minimal\n")
    yaml = hfvc.load_scenario(str(minimal), {}, str(ROOT)).controller.to_dict()
    assert cpp.keys() == yaml.keys() and len(cpp) >= 57
    for k in cpp:
        assert _same(cpp[k], yaml[k]), k
    # a scenario's keys: controller.<path>, except the Pipeline's localization.<path>, which sit
    # under localization. beside the camera localizer's own keys
    def path(key):
        if key.startswith("controller."):
            return key[len("controller."):]
        return key if key.startswith("localization.") and key in cpp else None

    cli_rows = {}
    for line in subprocess.run([CLI, "params"], check=True, capture_output=True, text=True).stdout.splitlines():
        cells = [c.strip() for c in line.split(" | ")]
        if line.startswith("| `") and path(cells[0].strip("|` ")):
            cli_rows[path(cells[0].strip("|` "))] = cells[3].strip("`")
    py_rows = {path(r["key"]): r["default"] for r in hfvc.scenario_params() if path(r["key"])}
    assert cli_rows == py_rows
    assert set(cli_rows) == set(cpp), set(cli_rows) ^ set(cpp)
    for k, text in cli_rows.items():
        assert _same(cpp[k], _value(text)), (k, cpp[k], text)


def test_a_pipeline_is_built_and_tuned_from_python_without_a_scenario():
    model = hfvc.RobotModel.from_urdf(str(ROOT / "models" / "lwr4.urdf"))
    p = hfvc.PipelineParams.defaults(7)
    p.supervisor.rest_time = 0.08          # nested attributes write through
    p.observer.velocity = "central_difference"
    p.control.K_nu_i = [100.0, 120.0]
    assert p.supervisor.rest_time == 0.08 and list(p.control.K_nu_i) == [100.0, 120.0]
    with pytest.raises(ValueError, match=r"^supervisor\.rest_time: must be a finite number in \[0, 10\] s \(got -1\)"):
        p.supervisor.rest_time = -1.0
    with pytest.raises(ValueError, match=r"^observer\.velocity: must be one of measured \| central_difference \(got 'x'\)"):
        p.observer.velocity = "x"
    with pytest.raises(ValueError, match=r"^observer\.gain\[2\]: must be a finite number in \(0, 10000\] 1/s"):
        p.observer.gain = [50, 50, -1, 50, 50, 50, 50]
    p.max_desired_force = 90.0             # within its own range, but above supervisor.max_force
    with pytest.raises(ValueError, match=r"^max_desired_force: must be below supervisor\.max_force \(got 90 >= 80\)"):
        hfvc.Pipeline(model, p, dt=1e-3)
    p.max_desired_force = 50.0
    pipe = hfvc.Pipeline(model, p, dt=2e-3)
    assert pipe.dt == 2e-3 and pipe.copy_params() == p and pipe.copy_params().supervisor.rest_time == 0.08
    with pytest.raises(ValueError, match=r"^dt: must be a finite number in \[1e-05, 0.1\] s \(got 0\)"):
        hfvc.Pipeline(model, p, dt=0.0)
    out = pipe.update(Q0, np.zeros(7), np.zeros(7), np.zeros(7))
    assert isinstance(out, hfvc.PipelineOutput)
    assert out.mode == "idle" and out.engage_blocker == "observer_not_ready" and out.tau.shape == (7,)
    for name in ("mode_changed", "F_d_capped", "joint_margin", "contact_available", "a_c", "e_f", "lambda_min",
                 "windup", "force_speed_limited", "K_hat", "k_f_scale", "residual", "contact_link", "frame_status"):
        getattr(out, name)  # every diagnostic is there
    # a scenario's parameters are a PipelineParams too
    s = hfvc.load(EXP1)
    assert s.controller.observer.velocity == "central_difference" and s.dt == 1e-3
    assert hfvc.Pipeline(scenario=s).copy_params() == s.controller
    assert hfvc.Pipeline(s.model, scenario=s).dt == s.dt


def test_the_proprioceptive_answer_is_in_every_output():
    """PipelineOutput.localization and .localization_used (issue 15): the localizer's answer each
    cycle. At rest, with no push, it has no force to place, and nothing goes into the contact mean."""
    model = hfvc.RobotModel.from_urdf(str(ROOT / "models" / "lwr4.urdf"))
    p = hfvc.PipelineParams.defaults(7)
    p.localization.source = "proprioceptive"
    pipe = hfvc.Pipeline(model, p, dt=1e-3)
    data = hfvc.RobotData(model)
    hfvc.compute_dynamics(model, data, Q0, np.zeros(7))
    for _ in range(400):  # past the residual's tare (0.1 s to settle, then 0.2 s)
        out = pipe.update(Q0, np.zeros(7), data.g, data.g)
    loc = out.localization
    assert set(loc) == {"status", "link", "point_link", "point", "normal", "F", "fit", "residual_norm",
                        "alternative_fit", "tracked", "best_fit", "from_prior"}
    assert loc["status"] == "no_force" and out.localization_used is False and loc["tracked"] is False
    assert loc["residual_norm"] < 1.0 and loc["point"].shape == (3,) and loc["F"].shape == (3,)
    assert out.engage_blocker == "no_contact"
    cam = hfvc.Pipeline(model, hfvc.PipelineParams.defaults(7), dt=1e-3).update(Q0, np.zeros(7), data.g, data.g)
    assert cam.localization["status"] == "no_force" and cam.localization["link"] == 0 and not cam.localization_used


def test_the_coded_log_columns_have_their_names_by_code():
    """hfvc.enum_names() decodes every coded column of the log, loc_status included: code i is
    the i-th name, as docs/simulation.md lists them (and it lists no other code)."""
    import re

    names = hfvc.enum_names()
    assert set(names) == {"mode", "stop_reason", "engage_blocker", "frame_status", "loc_status"}
    assert names["loc_status"] == ["valid", "no_force", "unexplained", "ambiguous", "confirming", "invalid_input",
                                   "unlocalizable"]
    doc = (ROOT / "docs" / "simulation.md").read_text()
    row = next((line for line in doc.splitlines() if line.startswith("| `loc_status` |")), None)
    assert row is not None, "docs/simulation.md has no loc_status row"
    listed = re.findall(r"(?:: |, )(\d+) ([a-z][a-z ]*?)(?= \(|,|;| \||$)", row)
    assert [(int(c), n) for c, n in listed] == [(i, n.replace("_", " ")) for i, n in enumerate(names["loc_status"])], listed


def test_python_parameter_mistakes_are_errors_not_silent():
    """What a careful user tries (issue 13's review): each is refused with the path, or works."""
    p = hfvc.PipelineParams.defaults(7)
    with pytest.raises(ValueError, match="read-only"):
        p.control.K_nu[0] = 99.0          # an in-place edit of a copy: refused, not lost
    with pytest.raises(ValueError, match="read-only"):
        p.observer.gain[:] = 10.0
    p.control.K_nu = [99.0, 60.0]         # the whole attribute: written
    assert list(p.control.K_nu) == [99.0, 60.0]
    for value in ("3", None, True, np.array([0.1])):
        with pytest.raises(ValueError, match=r"^supervisor\.rest_time: must be a number"):
            p.supervisor.rest_time = value
    with pytest.raises(ValueError, match=r"^robot_compensates_gravity: must be True or False"):
        p.robot_compensates_gravity = 1
    p.robot_compensates_gravity = np.bool_(False)
    assert p.robot_compensates_gravity is False
    with pytest.raises(ValueError, match=r"^contact_fixes: must be a number"):
        p.contact_fixes = True
    with pytest.raises(ValueError, match=r"^contact_fixes: must be an integer in \[0, 1000000\] \(got 1.5\)"):
        p.contact_fixes = 1.5
    p.contact_fixes = np.int64(10)
    assert p.contact_fixes == 10
    assert (p == None) is False and p != 3  # noqa: E711
    with pytest.raises(TypeError):
        hash(p)                            # mutable, compared by value
    # a scenario's parameters are changed in place, and the run uses them
    s = hfvc.load(EXP1)
    s.controller.supervisor.rest_time = 0.07
    assert s.controller.supervisor.rest_time == 0.07
    model = s.model
    # scenario= fixes the model, the parameters and the period: giving them too is an error
    with pytest.raises(ValueError, match=r"^dt: given together with scenario="):
        hfvc.Pipeline(scenario=s, dt=0.01)
    with pytest.raises(ValueError, match=r"^model: not the scenario's robot model"):
        hfvc.Pipeline(hfvc.RobotModel.from_urdf(str(ROOT / "models" / "lwr4.urdf")), scenario=s)
    for kw in ({"dt": 0.01}, {"observer_rate": 3.0}, {"include_gravity": True}):
        with pytest.raises(ValueError, match=rf"^{list(kw)[0]}: given together with scenario="):
            hfvc.HybridController(7, scenario=s, **kw)
    # the period is never a silent default
    for make in (lambda: hfvc.Pipeline(model), lambda: hfvc.Supervisor(),
                 lambda: hfvc.ResidualObserver(7, np.full(7, 50.0)),
                 lambda: hfvc.HybridController(7, observer_rate=50.0)):
        with pytest.raises(ValueError, match=r"^dt: the control period \[s\] must be given"):
            make()
    with pytest.raises(ValueError, match=r"^reason: must be one of released"):
        hfvc.Supervisor(dt=1e-3).stop("none")
    # the supervisor's inputs have physical ranges: a negative rank, singular value or speed is refused
    sup = hfvc.Supervisor(dt=1e-3)
    for kw, msg in (({"rank": -1}, r"^rank: must be an integer in \[0, 3\] \(got -1\)"),
                    ({"rank": 4}, r"^rank: must be an integer in \[0, 3\] \(got 4\)"),
                    ({"sigma_min": -0.1}, r"^sigma_min: must be >= 0 \(got -0.1\)"),
                    ({"force": -2.0}, r"^force: must be >= 0 \(got -2\)"),
                    ({"contact_age": -1.0}, r"^contact_age: must be >= 0"),
                    ({"F_d": 0.0}, r"^F_d: must be > 0 N \(got 0\)")):
        with pytest.raises(ValueError, match=msg):
            sup.step(force=kw.pop("force", 12.0), **kw)
    assert sup.mode == "idle"


def test_set_takes_a_section_and_names_a_section_given_as_a_value(tmp_path):
    s = hfvc.load(EXP1, {"controller.observer": "{gain: 40, tare_time: 0.3}"})
    assert np.all(s.controller.observer.gain == 40.0) and s.controller.observer.tare_time == 0.3
    with pytest.raises(ValueError, match=r"^controller\.supervisor: is a section, not a value: give its keys \(e\.g\. controller\.supervisor\."):
        hfvc.load(EXP1, {"controller.supervisor": "~"})


def test_the_null_space_joint_limit_term_from_python():
    """control.K_JL > 0 needs the joint limits: a scenario gives its robot's, plain params take
    q_lower and q_upper, and without them the error names the key."""
    s = hfvc.load(EXP1, sets={"controller.control.K_JL": 100})
    assert s.controller.control.K_JL == 100.0
    hfvc.HybridController(7, scenario=s)  # the scenario's model gives the limits
    model = hfvc.RobotModel.from_urdf(str(ROOT / "models" / "lwr4.urdf"))
    p = hfvc.PipelineParams.defaults(7).control
    p.K_JL = 100.0
    with pytest.raises(ValueError, match=r"^control\.K_JL: a joint-limit gain > 0 needs the joint limits \(got K_JL = 100 1/s\^2"):
        hfvc.HybridController(7, params=p, dt=1e-3, observer_rate=50.0)
    with pytest.raises(ValueError, match=r"^q_lower, q_upper: give both"):
        hfvc.HybridController(7, params=p, dt=1e-3, observer_rate=50.0, q_lower=model.position_lower)
    with pytest.raises(ValueError, match=r"^control\.K_JL: joint 1's limits must have lower < upper"):
        hfvc.HybridController(7, params=p, dt=1e-3, observer_rate=50.0, q_lower=np.ones(7), q_upper=-np.ones(7))
    with pytest.raises(ValueError, match=r"^q_lower: given together with scenario="):
        hfvc.HybridController(7, scenario=s, q_lower=np.ones(7))
    c = hfvc.HybridController(7, params=p, dt=1e-3, observer_rate=50.0,
                              q_lower=model.position_lower, q_upper=model.position_upper)
    c.reset(Q0)


def test_the_gravity_fit_is_reported_and_a_configuration_it_cannot_serve_is_refused():
    """Pipeline.gravity_fit (docs/method.md#gravity-fit): at rest, links 5 % heavier than the model
    (tau_msr = 1.05 g while the robot reports g), the fit to the start-up tare finds the scale. A
    residual gravity that is not the one the command lacks is a ValueError naming both keys."""
    model = hfvc.RobotModel.from_urdf(str(ROOT / "models" / "lwr4.urdf"))
    p = hfvc.PipelineParams.defaults(7)
    p.observer.gravity_fit.load = True
    p.observer.gravity_fit.scale = True
    pipe = hfvc.Pipeline(model, p, dt=1e-3)
    data = hfvc.RobotData(model)
    hfvc.compute_dynamics(model, data, Q0, np.zeros(7))
    assert pipe.gravity_fit["fitted"] is False
    for _ in range(400):
        pipe.update(Q0, np.zeros(7), 1.05 * data.g, data.g)
    fit = pipe.gravity_fit
    assert set(fit) == {"fitted", "rejected", "scale", "mass", "moment", "dg", "dg0"}
    assert fit["fitted"] and not fit["rejected"]
    assert abs(fit["scale"] - 0.05) < 2e-3
    assert np.allclose(fit["dg0"], 0.05 * data.g, atol=0.02 * np.abs(0.05 * data.g).max())
    p.observer.use_robot_gravity = False
    with pytest.raises(ValueError, match=r"observer\.gravity_fit: needs the residual's gravity to be the one added to "
                                         r"the command: observer\.use_robot_gravity and robot_compensates_gravity both "
                                         r"true or both false \(got false and true\)"):
        hfvc.Pipeline(model, p, dt=1e-3)


def test_the_human_partner_refuses_absurd_input_and_keeps_its_state():
    h = hfvc.HumanPartner(hfvc.load(EXP1))
    x0 = np.array([0.4, 0.0, 0.6])
    h.reset(x0)
    assert np.all(np.isfinite(h.force(0.5, x0, np.zeros(3))))
    for x, t in ((np.full(3, -1e308), 0.6), (np.full(3, 1e200), 0.6), (x0, 1e308)):  # (1e200: away from the hand)
        with pytest.raises(ValueError, match=r"^HumanPartner\.force: \|x\| and \|xd\| must be <= 1e3 m and m/s, \|t\| <= 1e9 s"):
            h.force(t, x, np.zeros(3))
    # the refused calls left the partner as it was: it goes on as one that never saw them
    twin = hfvc.HumanPartner(hfvc.load(EXP1))
    twin.reset(x0)
    twin.force(0.5, x0, np.zeros(3))
    for t in (0.7, 1.0, 2.0):
        np.testing.assert_array_equal(h.force(t, x0, np.zeros(3)), twin.force(t, x0, np.zeros(3)))
    with pytest.raises(ValueError, match=r"^x: must be finite \(got nan at flat index 0\)"):
        h.force(0.7, np.full(3, np.nan), np.zeros(3))
    with pytest.raises(ValueError, match=r"^HumanPartner\.force: t, x and xd must be finite"):
        h.force(np.inf, x0, np.zeros(3))


def test_an_overflowing_observer_sample_is_an_error_and_clears_the_observer():
    """ResidualObserver::update refuses a sample that makes r overflow and clears itself: from
    Python that is a ValueError naming the inputs, not a silent r = 0."""
    op = hfvc.ResidualObserverParams()
    op.gain, op.tare_time = np.full(7, 50.0), 0.0
    obs = hfvc.ResidualObserver(7, params=op, dt=1e-3)
    for _ in range(10):
        r = obs.update(np.zeros(7), np.full(7, 1.0), np.zeros(7))
    assert np.all(r != 0.0)
    huge = np.full(7, 1e308)
    assert np.all(np.isfinite(obs.update(np.zeros(7), huge, huge)))  # dt (tau + beta) = 2e305: finite
    with pytest.raises(ValueError, match=r"p, tau, beta: .*overflow.*cleared"):
        obs.update(np.zeros(7), huge, huge)  # the filtered innovation overflows
    np.testing.assert_array_equal(obs.r, np.zeros(7))


def test_the_supervisor_takes_the_localizers_fit_and_stops_on_a_sustained_misfit():
    """Supervisor.step(misfit=) (docs/safety.md#misfit): a fit above max_misfit throughout the
    touch stops the arm 173 cycles after engagement (tau ln 2 at 1 kHz), as in C++; a fit at the
    threshold, or none (< 0), never does; NaN is refused."""
    sup = hfvc.Supervisor(dt=1e-3)
    while sup.step(15.0, misfit=1.0)[0] != "engaged":
        pass
    steps = 0
    while sup.mode == "engaged" and steps < 1000:
        mode, reason = sup.step(15.0, misfit=1.0)
        steps += 1
    assert (steps, reason) == (173, "misfit")
    for fit in (hfvc.SupervisorParams().max_misfit, -1.0):
        s = hfvc.Supervisor(dt=1e-3)
        for _ in range(600):
            s.step(15.0, misfit=fit)
        assert s.mode == "engaged", fit
    with pytest.raises(ValueError, match=r"misfit: must be a finite number \(got nan\)"):
        sup.step(15.0, misfit=float("nan"))
