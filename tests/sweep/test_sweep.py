"""`hfvc sweep` (python/hfvc/sweep.py, docs/sweeps.md): the SWEEP.yaml checks, the sampling, the
execution on Ray (failure isolation, timeouts, resumption, Ctrl-C), the output folder's rules,
exact replay, and the report in headless Chromium.

The real-run cases use experiment 1 (0.25 s a run) and experiment 2 (1.1 s a run) on 2 local
workers; the failure cases use tasks written here, so that a raise, a worker crash and a hang
are certain.
"""
import csv
import hashlib
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
CLI = os.environ.get("HFVC_CLI", str(ROOT / "build" / "hfvc"))
EXP1 = str(ROOT / "experiments" / "exp1_link6_line.yaml")
EXP2 = str(ROOT / "experiments" / "exp2_link7_circle.yaml")

from hfvc import sweep  # noqa: E402
from hfvc.sweep_report import wilson  # noqa: E402


def spec_file(tmp_path, name="s.yaml", **fields):
    body = {"name": "t", "base": EXP1, "samples": 4, "seed": 5,
            "sample": {"camera.seed": "seed", "plant.seed": "seed", "human.seed": "seed"}}
    body.update(fields)
    p = tmp_path / name
    p.write_text(yaml.safe_dump(body))
    return p


def cli(*args, **kw):
    return subprocess.run([CLI, *map(str, args)], capture_output=True, text=True, **kw)


def sha(p):
    return hashlib.sha256(Path(p).read_bytes()).hexdigest()


# ------------------------------------------------------------------ SWEEP.yaml
@pytest.mark.parametrize("fields, message", [
    ({"samples": 0}, "samples: must be in [1, 10000000] (got 0)"),
    ({"samples": 2.5}, "samples: must be an integer"),
    ({"sample": {"human.stiffness": {"dist": "uniform", "low": 5, "high": 1}}},
     "sample.human.stiffness.high: must be in [5, 1000000000000] (got 1)"),
    ({"sample": {"human.stiffness": {"dist": "gamma"}}},
     "sample.human.stiffness.dist: must be one of uniform, log_uniform, normal, choice, integer, seed (got 'gamma')"),
    ({"sample": {"human.stiffness": {"dist": "log_uniform", "low": 0, "high": 1}}}, "must be > 0 for log_uniform"),
    ({"sample": {"human.stiffness": {"dist": "uniform", "low": 1}}}, "sample.human.stiffness: needs 'high'"),
    ({"sample": {"human.stiffness": {"dist": "choice", "values": []}}}, "values: must be a non-empty list"),
    ({"derived": {"c": {"kind": "contact", "links": []}}}, "derived.c.links: must be a non-empty list"),
    ({"derived": {"c": {"kind": "teleport"}}}, "derived.c.kind: must be one of contact, posture"),
    ({"derived": {"c": {"kind": "contact", "links": [6], "cone_deg": 95}}}, "derived.c.cone_deg: must be in [0, 89]"),
    ({"bounds": {"rms_force_error": {"op": "<", "value": 1}}}, "bounds.rms_force_error.op: must be '<=' or '>='"),
    ({"safety": ["speed"]}, "safety: must be true, false or a list of torque, force_cap, rest, finite"),
    ({"colour": "red"}, "colour: unknown key"),
    ({"base": "nowhere.yaml"}, "base: the scenario 'nowhere.yaml' does not exist"),
    ({"timeout": 0}, "timeout: must be in [1, 86400] (got 0)"),
    ({"bounds": {"rms_force_eror": {"op": "<=", "value": 1}}}, "bounds.rms_force_eror: unknown metric; the metrics are:"),
    ({"set": 5}, "set: must be a mapping of scenario keys to values (got 5)"),
    ({"marks": 5}, "marks: must be a mapping of sampled keys to values (got 5)"),
    ({"maps": [["human.stiffness", "reference.F_d"]]}, "maps: 'human.stiffness' is not a sampled key"),
    ({"derived": {"plant.fr": {"kind": "posture"}}}, "derived: a name must be a word without dots (got 'plant.fr')"),
    ({"sample": {"human.stiffness": {"dist": "integer", "low": 1, "high": 1e30}}},
     "sample.human.stiffness.high: must be in [1, 9007199254740992] (got 1e+30)"),
    ({"sample": {"human.stiffness": {"dist": "uniform", "low": -1e308, "high": 1e308}}},
     "sample.human.stiffness.low: must be in [-1000000000000, 1000000000000] (got -1e+308)"),
])
def test_a_bad_sweep_file_is_refused_with_the_key_range_and_value(tmp_path, fields, message):
    p = spec_file(tmp_path, **fields)
    with pytest.raises(sweep.SweepError) as e:
        sweep.load_spec(p)
    assert message in str(e.value)
    r = cli("sweep", p, "--out", tmp_path / "out")
    assert r.returncode == 2 and message in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists()


def test_a_bad_scenario_value_is_refused_before_any_run_with_the_error_of_hfvc_validate(tmp_path):
    p = spec_file(tmp_path, sample={"human.stiffness": {"dist": "uniform", "low": -10, "high": -5}})
    r = cli("sweep", p, "--out", tmp_path / "out")
    assert r.returncode == 2
    v = cli("validate", EXP1, "--set", "human.stiffness=-7")
    assert v.returncode == 2
    # "hfvc: invalid scenario '...': human.stiffness: must be ... (got -7.000000)"
    why = v.stderr.split("': ", 1)[1].rsplit("(got", 1)[0]
    assert why.startswith("human.stiffness:") and why in r.stderr, (why, r.stderr)
    assert "sample 0:" in r.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("fields, message", [
    ({"sample": {"human.stiffness": {"dist": "normal", "mean": 0, "std": 1, "low": 1000, "high": 2000}}},
     "sample.human.stiffness: a normal(0, 1) gave no value inside [1000, 2000] in 1000 draws"),
    ({"derived": {"f": {"kind": "scale", "keys": ["plant.integrator"], "factor": {"dist": "uniform", "low": 1, "high": 2}}}},
     "derived.f.keys: 'plant.integrator' is not a number or a list of numbers, so it cannot be scaled (got 'euler')"),
    ({"derived": {"f": {"kind": "scale", "keys": ["plant.nothing"], "factor": {"dist": "uniform", "low": 1, "high": 2}}}},
     "derived.f.keys: 'plant.nothing' is not a scenario key"),
    ({"set": {"foo.bar": 1}, "derived": {"c": {"kind": "contact", "links": [6]}}}, "set: foo.bar: unknown key"),
])
def test_a_sweep_that_cannot_be_drawn_is_refused_before_any_run(tmp_path, fields, message):
    p = spec_file(tmp_path, **fields)
    r = cli("sweep", p, "--out", tmp_path / "out")
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()


def test_every_metric_of_a_run_is_known_so_a_misspelt_bound_is_an_error():
    import hfvc

    names = set(hfvc.run(EXP1)["metrics"]) | set(hfvc.run(EXP2)["metrics"])
    assert names == set(sweep.METRICS)


def test_bad_command_lines(tmp_path):
    p = spec_file(tmp_path)
    r = cli("sweep", p, "--out", tmp_path / "o", "--workers", "0")
    assert r.returncode == 2 and "--workers must be in [1, 4096] (got 0)" in r.stderr
    r = cli("sweep", p)
    assert r.returncode == 2 and "--out" in r.stderr


def test_set_fixes_a_scenario_value_for_every_sample_and_is_part_of_the_sweep(tmp_path):
    p = spec_file(tmp_path)
    plain, fixed = sweep.load_spec(p), sweep.load_spec(p, sweep.parse_sets(["controller.control.K_PN=[5, 5, 5, 5, 50, 50, 50]"]))
    assert fixed["set"] == {"controller.control.K_PN": [5, 5, 5, 5, 50, 50, 50]}
    assert sweep.spec_hash(plain) != sweep.spec_hash(fixed)  # a folder begun without it is not resumed
    s0 = sweep.draw_samples(fixed)[0]
    assert s0["controller.control.K_PN"] == [5, 5, 5, 5, 50, 50, 50]
    assert "controller.control.K_PN=[5, 5, 5, 5, 50, 50, 50]" in sweep.replay_command(fixed, sweep.scenario_sets(s0, fixed))
    # on a sampled key: the drawn value replaced after the draws, every other key as drawn
    spec2 = spec_file(tmp_path, "s2.yaml", sample={"camera.seed": "seed", "plant.seed": "seed",
                                                   "human.stiffness": {"dist": "uniform", "low": 200, "high": 900}},
                      derived={"p": {"kind": "posture", "margin": 0.3}})
    a = sweep.draw_samples(sweep.load_spec(spec2))
    b = sweep.draw_samples(sweep.load_spec(spec2, {"human.stiffness": 450.0}))
    assert [x["human.stiffness"] for x in b] == [450.0] * 4 and len({x["human.stiffness"] for x in a}) == 4
    assert [{k: v for k, v in x.items() if k != "human.stiffness"} for x in a] == \
        [{k: v for k, v in x.items() if k != "human.stiffness"} for x in b]
    for args, message in [(["K_PN"], "--set: expected KEY=VALUE, e.g. controller.control.K_PN=5 (got 'K_PN')"),
                          (["robot.q0=[0, 0, 0, 1, 0, 0, 0]"], "--set robot.q0=[0, 0, 0, 1, 0, 0, 0]: a derived key"),
                          (["controller.control.K_PN=[5"], "--set controller.control.K_PN: the value '[5' is not valid YAML")]:
        r = cli("sweep", spec2 if "q0" in args[0] else p, "--out", tmp_path / "out", "--set", *args)
        assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr, r.stderr
    # a value out of range: the error of hfvc validate, before any run
    r = cli("sweep", p, "--out", tmp_path / "out", "--set", "controller.control.K_PN=-1")
    assert r.returncode == 2 and "--set: " in r.stderr and "controller.control.K_PN" in r.stderr and "(got -1" in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()
    # a folder begun with other fixed values names them (the marker is written before any run)
    d = sweep.SweepDir(tmp_path / "begun", fixed)
    with pytest.raises(sweep.SweepError, match=r"other fixed values .*controller.control.K_PN: \[5, 5, 5, 5, 50, 50, 50\] "
                                               r"there, '\(unset\)' now"):
        sweep.SweepDir(d.path, plain)


# ------------------------------------------------------------------ sampling
def test_samples_are_reproducible_and_do_not_depend_on_the_count(tmp_path):
    spec = sweep.load_spec(ROOT / "sweeps" / "robustness_lwr4.yaml")
    a = sweep.draw_samples({**spec, "samples": 8})
    b = sweep.draw_samples({**spec, "samples": 4})
    assert a[:4] == b
    assert a == sweep.draw_samples({**spec, "samples": 8})
    assert len({json.dumps(s, sort_keys=True) for s in a}) == 8
    for s in a:
        assert 200 <= s["human.stiffness"] <= 5000 and 5 <= s["reference.F_d"] <= 30
        assert math.hypot(*s["reference.nu_d"]) <= 0.04
        assert 0.5 <= s["friction.factor"] <= 2.0 and 0.5 <= s["camera_noise.factor"] <= 3.0
        assert s["human.link"] in (5, 6, 7)


def test_the_camera_free_robustness_sweep_draws_the_same_samples_without_the_camera():
    """sweeps/robustness_lwr4_proprio.yaml says sample i is sample i of robustness_lwr4 without
    its camera: every value it draws is the camera sweep's, and the base has no camera."""
    cam = sweep.load_spec(ROOT / "sweeps" / "robustness_lwr4.yaml")
    free = sweep.load_spec(ROOT / "sweeps" / "robustness_lwr4_proprio.yaml")
    assert cam["set"] == free["set"] and cam["bounds"] == free["bounds"]
    a = sweep.draw_samples({**cam, "samples": 12})
    b = sweep.draw_samples({**free, "samples": 12})
    for x, y in zip(a, b):
        assert {k: x[k] for k in y} == y
        assert set(x) - set(y) == {"camera.lateral_noise_px", "camera_noise.factor"}
    assert "camera" not in yaml.safe_load(Path(free["base"]).read_text())


def test_the_link_4_sweep_is_the_camera_free_sweep_with_its_contact_on_link_4():
    """sweeps/robustness_lwr4_proprio_link4.yaml (docs/method.md#lower-links) differs from the
    camera-free sweep only in the contact's link and the sample count: every draw is on link 4,
    with the same law, bounds, base and posture draws."""
    free = sweep.load_spec(ROOT / "sweeps" / "robustness_lwr4_proprio.yaml")
    link4 = sweep.load_spec(ROOT / "sweeps" / "robustness_lwr4_proprio_link4.yaml")
    assert link4["set"] == free["set"] and link4["bounds"] == free["bounds"] and link4["base"] == free["base"]
    assert link4["derived"]["contact"] == {**free["derived"]["contact"], "links": [4]}
    a = sweep.draw_samples({**link4, "samples": 12})
    b = sweep.draw_samples({**free, "samples": 12})
    assert all(x["human.link"] == 4 for x in a)
    assert [x["robot.q0"] for x in a] == [y["robot.q0"] for y in b]


def test_a_joint_limit_stop_names_its_joint_and_whether_it_was_a_position_or_a_speed():
    """results.csv's stop_joint and stop_joint_kind come from the measured q and dq of the first
    stopping row, against the scenario's own limits and thresholds."""
    import hfvc
    s = hfvc.load(EXP1)
    lo, hi = np.asarray(s.model.position_lower), np.asarray(s.model.position_upper)
    vmax = np.asarray(s.model.velocity_limit)
    q = 0.5 * (lo + hi)
    log = {"t": np.array([0.0, 0.001, 0.002])}
    for j in range(7):
        log[f"q{j + 1}"] = np.full(3, q[j])
        log[f"dq{j + 1}"] = np.full(3, 0.1 * vmax[j])
    stop = [{"t": 0.001, "reason": "joint_limit", "rest": 0.1}]
    log["q6"][1] = hi[5] - 0.5 * s.controller.supervisor.min_joint_margin  # joint 6 near its upper limit
    assert sweep.joint_limit_stop(log, s, stop) == (6, "position")
    log["q6"][1] = q[5]
    log["dq4"][1] = -0.95 * vmax[3]  # joint 4 the fastest, relative to its limit
    assert sweep.joint_limit_stop(log, s, stop) == (4, "speed")
    assert sweep.joint_limit_stop(log, s, [{"t": 0.001, "reason": "released", "rest": 0.1}]) == (None, None)


def test_random_postures_keep_their_margin_and_contacts_are_physical():
    import hfvc

    spec = sweep.load_spec(ROOT / "sweeps" / "robustness_lwr4.yaml")
    samples = sweep.draw_samples({**spec, "samples": 40})
    model = hfvc.load(EXP1).model
    lo, hi = np.asarray(model.position_lower), np.asarray(model.position_upper)
    data = hfvc.RobotData(model)
    for i, s in enumerate(samples):
        q = np.asarray(s["robot.q0"])
        assert np.all(q >= lo + 0.3 - 1e-12) and np.all(q <= hi - 0.3 + 1e-12)
        # the sampler's own answer, again from the same generator draw: the sampled point is the
        # one it returned, on the link's surface, and the push is within 30 deg of the inward normal
        hfvc.compute_dynamics(model, data, q, np.zeros(7))
        hfvc.compute_contact_kinematics(model, data, s["human.link"], s["human.point"])
        assert np.isfinite(data.x_c).all()
        d = np.asarray(s["human.direction"])
        assert abs(np.linalg.norm(d) - 1) < 1e-12
    # the contact sampler itself, at many postures: cone, magnitude, point = kinematics
    rng = np.random.default_rng(3)
    for k in range(60):
        q = rng.uniform(lo + 0.3, hi - 0.3)
        c = hfvc.sample_contact(model, q, 5 + k % 3, k + 1, 5.0, 30.0, 30.0)
        if c is None:
            continue
        f, n = np.asarray(c["force"]), np.asarray(c["normal"])
        assert 5 - 1e-9 <= np.linalg.norm(f) <= 30 + 1e-9
        assert np.degrees(np.arccos(np.clip(-f @ n / np.linalg.norm(f), -1, 1))) <= 30 + 1e-6
        hfvc.compute_dynamics(model, data, q, np.zeros(7))
        hfvc.compute_contact_kinematics(model, data, c["link"], c["point_link"])
        assert np.allclose(data.x_c, c["point"], atol=1e-12)
    with pytest.raises(ValueError, match=r"max_angle_deg: must be in \[0, 90\) deg \(got 95"):
        hfvc.sample_contact(model, lo + 0.3, 6, 1, 5.0, 30.0, 95.0)


# ------------------------------------------------------------------ execution (tasks written here)
def fake_task_factory(calls_dir):
    """A task that raises on sample 1, kills its worker on sample 2, hangs on sample 3, and
    otherwise returns a row; each call leaves a file in calls_dir."""
    def task(base, sets, spec):
        import os as _os
        import time as _time
        from pathlib import Path as _P

        tag = sets["human.seed"]
        (_P(calls_dir) / f"{tag}-{_time.monotonic_ns()}").write_text("")
        k = sets["human.seed"] % 1000
        if k == 1:
            raise RuntimeError("sample one fails on purpose")
        if k == 2:
            _os._exit(3)
        if k == 3:
            _time.sleep(60)
        return {"ok": True, "safety_ok": True, "bounds_ok": True, "engaged": True, "metric.x": float(k),
                "checks_failed": "", "stop_reasons": "released", "wall_time": 0.0}
    return task


@pytest.fixture(scope="module")
def ray_local():
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    yield
    ray.shutdown()


def fake_spec(tmp_path, n=6):
    # human.seed = 1000 i + i (choice over crafted values), so the task knows its sample
    return spec_file(tmp_path, samples=n, timeout=4,
                     sample={"human.seed": {"dist": "choice", "values": [0]}}), n


def test_a_sample_that_raises_crashes_or_hangs_is_recorded_and_the_sweep_goes_on(tmp_path, ray_local, monkeypatch):
    p, n = fake_spec(tmp_path)
    monkeypatch.setattr(sweep, "draw_samples", lambda spec: [{"human.seed": 1000 + i} for i in range(n)])
    calls = tmp_path / "calls"
    calls.mkdir()
    d, spec, rows, interrupted = sweep.run_sweep(p, tmp_path / "out", workers=2, task=fake_task_factory(calls))
    assert not interrupted and sorted(rows) == list(range(n))
    assert rows[1]["status"] == "failed" and "sample one fails on purpose" in rows[1]["error"]
    assert rows[2]["status"] == "failed" and rows[2]["error"]  # the worker died
    assert rows[3]["status"] == "timeout" and "within 4 s" in rows[3]["error"]
    for i in (0, 4, 5):
        assert rows[i]["status"] == "done" and rows[i]["metric.x"] == i
    with open(tmp_path / "out" / "results.csv") as f:
        table = list(csv.DictReader(f))
    assert [int(r["sample"]) for r in table] == list(range(n))
    assert table[1]["status"] == "failed" and "on purpose" in table[1]["error"]

    # resumption: nothing is run again ...
    before = {f.name: sha(f) for f in (tmp_path / "out" / "samples").iterdir()}
    ncalls = len(list(calls.iterdir()))
    sweep.run_sweep(p, tmp_path / "out", workers=2, task=fake_task_factory(calls))
    assert len(list(calls.iterdir())) == ncalls
    assert {f.name: sha(f) for f in (tmp_path / "out" / "samples").iterdir()} == before
    # ... except a sample whose result is missing
    (tmp_path / "out" / "samples" / "000004.json").unlink()
    sweep.run_sweep(p, tmp_path / "out", workers=2, task=fake_task_factory(calls))
    new = sorted(c.name.split("-")[0] for c in calls.iterdir())
    assert len(new) == ncalls + 1 and new.count("1004") == 2


def test_a_changed_base_a_corrupt_sample_or_a_stray_file_is_never_mixed_in(tmp_path, ray_local, monkeypatch):
    (tmp_path / "experiments").mkdir()  # a copy of the repository's layout: experiments/, models/
    (tmp_path / "models").symlink_to(ROOT / "models")
    shutil.copy(ROOT / "experiments" / "acceptance.yaml", tmp_path / "experiments")
    base = tmp_path / "experiments" / "base.yaml"
    shutil.copy(EXP1, base)
    p, n = fake_spec(tmp_path, 4)
    spec = yaml.safe_load(p.read_text())
    spec["base"] = str(base)
    p.write_text(yaml.safe_dump(spec))
    monkeypatch.setattr(sweep, "draw_samples", lambda spec: [{"human.seed": 1000 + 4 + i} for i in range(n)])
    calls = tmp_path / "calls"
    calls.mkdir()
    out = tmp_path / "out"
    sweep.run_sweep(p, out, workers=2, task=fake_task_factory(calls))
    ncalls = len(list(calls.iterdir()))
    # a user's file in samples/ with a number beyond the sweep: left alone, not counted
    (out / "samples" / "000099.json").write_text('{"sample": 99, "status": "done"}')
    _, _, rows, _ = sweep.run_sweep(p, out, workers=2, task=fake_task_factory(calls))
    assert sorted(rows) == list(range(n)) and (out / "samples" / "000099.json").exists()
    # a sample file changed: refused before anything runs, the file kept
    f = out / "samples" / "000001.json"
    f.write_text('{"sample": 1}')
    with pytest.raises(sweep.SweepError, match="000001.json' changed since this sweep wrote it"):
        sweep.run_sweep(p, out, workers=2, task=fake_task_factory(calls))
    assert f.read_text() == '{"sample": 1}' and len(list(calls.iterdir())) == ncalls
    f.unlink()
    sweep.run_sweep(p, out, workers=2, task=fake_task_factory(calls))
    assert len(list(calls.iterdir())) == ncalls + 1
    # the base scenario's contents changed: the folder holds a sweep of another scenario
    base.write_text(base.read_text().replace("stiffness: 500", "stiffness: 600"))
    with pytest.raises(sweep.SweepError, match="holds a sweep of another SWEEP.yaml"):
        sweep.run_sweep(p, out, workers=2, task=fake_task_factory(calls))


def test_the_output_folder_is_never_taken_from_the_user(tmp_path, ray_local, monkeypatch):
    p, n = fake_spec(tmp_path, 2)
    monkeypatch.setattr(sweep, "draw_samples", lambda spec: [{"human.seed": 1000 + 4 + i} for i in range(n)])
    calls = tmp_path / "calls"
    calls.mkdir()
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    with pytest.raises(sweep.SweepError, match="is not an hfvc sweep"):
        sweep.run_sweep(p, mine, workers=2, task=fake_task_factory(calls))
    assert [x.name for x in mine.iterdir()] == ["notes.txt"]
    out = tmp_path / "out"
    sweep.run_sweep(p, out, workers=2, task=fake_task_factory(calls))
    # another SWEEP.yaml (or this one changed) does not resume into it
    q = spec_file(tmp_path, "other.yaml", samples=3, timeout=4, sample={"human.seed": {"dist": "choice", "values": [0]}})
    with pytest.raises(sweep.SweepError, match="holds a sweep of another SWEEP.yaml"):
        sweep.run_sweep(q, out, workers=2, task=fake_task_factory(calls))
    # a file of the sweep that the user changed is not overwritten
    (out / "results.csv").write_text("my edits")
    with pytest.raises(sweep.SweepError, match="results.csv' changed since this sweep wrote it"):
        sweep.run_sweep(p, out, workers=2, task=fake_task_factory(calls))
    assert (out / "results.csv").read_text() == "my edits"
    # a user's extra file in the sweep folder stays
    (out / "results.csv").unlink()
    (out / "README.txt").write_text("mine")
    sweep.run_sweep(p, out, workers=2, task=fake_task_factory(calls))
    assert (out / "README.txt").read_text() == "mine"


# ------------------------------------------------------------------ real runs
def test_a_failing_sample_replays_exactly_from_its_command(tmp_path):
    import shlex

    spec = sweep.load_spec(ROOT / "sweeps" / "robustness_lwr4.yaml")
    sets = sweep.scenario_sets(sweep.draw_samples({**spec, "samples": 1})[0], spec)
    row = sweep.run_sample(spec["base"], sets, spec)
    cmd = shlex.split(sweep.replay_command(spec, sets))
    assert cmd[:3] == ["./build/hfvc", "run", "experiments/exp1_link6_line.yaml"]
    out = tmp_path / "replay"
    cmd[0], cmd[cmd.index("--out") + 1] = CLI, str(out)
    r = subprocess.run(cmd + ["--no-plots"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    metrics = json.loads((out / "summary.json").read_text())["metrics"]
    for k, m in metrics.items():
        a, b = m["value"], row[f"metric.{k}"]
        assert (a is None and b is None) or a == pytest.approx(b, rel=1e-9, abs=1e-12), k


def chromium():
    for c in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(c):
            return shutil.which(c)
    pytest.fail("headless Chromium is not installed (scripts/test.sh installs Debian's chromium)")


CHROME_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                "--disable-background-networking", "--disable-component-update", "--disable-sync",
                "--hide-scrollbars"]


def test_a_20_sample_sweep_on_2_workers_and_its_report_in_chromium(tmp_path):
    p = spec_file(tmp_path, samples=20, bounds="acceptance")
    out = tmp_path / "out"
    r = cli("sweep", p, "--out", out, "--workers", "2")
    assert r.returncode == 0, r.stderr
    with open(out / "results.csv") as f:
        table = list(csv.DictReader(f))
    assert len(table) == 20 and all(t["status"] == "done" for t in table)
    for t in table:
        assert float(t["metric.rms_force_error"]) <= 1.5 and t["bound.path_slope_error"] in ("True", "False")
        assert json.loads(t["set.camera.seed"]) > 0
        # only the seeds vary: the task is the same for every sample, and is not checked (feasibility)
        assert t["feasible"] == "" and "task.reason" not in t
    html = (out / "report.html").read_text()
    assert "over the feasible tasks" not in html
    assert "Wilson" in html and "bound rms_force_error" in html and html.count("data:image/png;base64,") == 2
    assert (out / "figures" / "metrics_ecdf.png").stat().st_size > 10_000
    # the same command again finds everything done
    t0 = time.monotonic()
    r2 = cli("sweep", p, "--out", out, "--workers", "2")
    assert r2.returncode == 0 and "20/20 samples" in r2.stdout
    assert time.monotonic() - t0 < 60  # (a bound on a hang, not a timing claim)

    chrome = chromium()
    prof = tmp_path / "profile"
    shot = tmp_path / "report.png"
    dom = subprocess.run([chrome, *CHROME_FLAGS, f"--user-data-dir={prof}", "--virtual-time-budget=5000",
                          "--dump-dom", (out / "report.html").as_uri()], capture_output=True, text=True, timeout=120)
    assert 'data-images-total="2"' in dom.stdout and 'data-images-loaded="2"' in dom.stdout, dom.stdout[-500:]
    subprocess.run([chrome, *CHROME_FLAGS, f"--user-data-dir={prof}", "--window-size=1300,2400",
                    f"--screenshot={shot}", (out / "report.html").as_uri()], capture_output=True, timeout=120)
    from PIL import Image

    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    assert img.shape[0] == 2400 and img.shape[1] == 1300
    # not a blank page: the figures' blue ECDF lines and dark text are there
    assert (img.std(axis=2) > 40).mean() > 0.0005 and (img.sum(axis=2) < 200).mean() > 0.002
    shutil.copy(shot, out / "figures" / "report_screenshot_test.png")


def test_a_drawn_task_gets_its_feasibility_and_an_error_in_it_keeps_the_run(tmp_path, monkeypatch):
    import hfvc
    from hfvc import sweep_report
    from hfvc.feasibility import task_feasibility

    p = spec_file(tmp_path, samples=2, derived={"posture": {"kind": "posture", "margin": 0.3},
                                                "contact": {"kind": "contact", "links": [6, 7]},
                                                "nu": {"kind": "planar_velocity", "max_speed": 0.04}})
    spec = sweep.load_spec(p)
    sets = sweep.scenario_sets(sweep.draw_samples(spec)[0], spec)
    row = sweep.run_sample(spec["base"], sets, spec)
    # the row's columns are the check's on the same scenario (it reads the draw only, not the run)
    want = task_feasibility(hfvc.load(spec["base"], sets))
    assert row["feasible"] is want["feasible"] and row["task.reason"] == want["reason"]
    assert row["task.min_margin"] == pytest.approx(want["min_margin"]) and (row["task.reason"] == "") == row["feasible"]
    # an error in the check: the run's row is kept, its feasibility unknown and left out of the rates
    monkeypatch.setattr(sweep, "task_feasibility", lambda s: 1 / 0)
    bad = sweep.run_sample(spec["base"], sets, spec)
    assert bad["feasible"] is None and bad["task.reason"].startswith("error: ZeroDivisionError")
    assert bad["ok"] == row["ok"] and bad["metric.rms_force_error"] == row["metric.rms_force_error"]
    rates = {name: (k, m) for name, k, m, *_ in sweep_report.check_rates(spec, [{**row, "status": "done"},
                                                                                 {**bad, "status": "done"}])}
    assert rates["kinematically feasible task (hfvc.feasibility; 1 unknown, left out)"] == (int(row["feasible"]), 1)


def test_ctrl_c_leaves_a_consistent_folder_and_the_next_call_finishes_it(tmp_path):
    p = spec_file(tmp_path, base=EXP2, samples=10)
    out = tmp_path / "out"
    proc = subprocess.Popen([CLI, "sweep", str(p), "--out", str(out), "--workers", "2"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and proc.poll() is None:
        if len(list((out / "samples").glob("*.json"))) >= 2:
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    done = sorted((out / "samples").glob("*.json"))
    assert 2 <= len(done) < 10
    for f in done:
        json.loads(f.read_text())  # whole
    with open(out / "results.csv") as f:
        assert len(list(csv.DictReader(f))) == len(done)
    assert not list(out.rglob("*.tmp*"))
    kept = {f.name: sha(f) for f in done}
    r = cli("sweep", p, "--out", out, "--workers", "2", "--no-report")
    assert r.returncode == 0 and "10/10 samples" in r.stdout, r.stderr
    assert {f.name: sha(f) for f in (out / "samples").glob("*.json") if f.name in kept} == kept


def test_wilson_interval():
    lo, hi = wilson(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)
    assert wilson(10, 10)[1] == pytest.approx(1.0) and wilson(10, 10)[0] == pytest.approx(0.7225, abs=1e-4)
    assert wilson(0, 100)[0] == pytest.approx(0.0, abs=1e-12) and wilson(0, 100)[1] == pytest.approx(0.0370, abs=1e-4)
