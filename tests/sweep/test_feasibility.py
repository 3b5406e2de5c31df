"""The kinematic feasibility of a drawn task (hfvc/feasibility.py), on tasks whose answer is
known from the geometry: the paper's experiment 1, a path that stretches the LWR4's elbow
straight (a singularity: no joint speed can follow it), and a posture that may not engage."""
from pathlib import Path

import numpy as np
import pytest

import hfvc
from hfvc.feasibility import task_feasibility

ROOT = Path(__file__).resolve().parents[2]
EXP1 = str(ROOT / "experiments" / "exp1_link6_line.yaml")


def test_the_papers_experiment_1_is_feasible_with_the_minimum_norm_joint_speed():
    s = hfvc.load(EXP1)
    task = task_feasibility(s)
    assert task["feasible"], task["reason"]
    assert task["strategy"] == "min_norm"
    # the margins it reports are the ones it checked
    assert task["min_margin"] >= s.controller.supervisor.min_joint_margin
    assert 0 < task["max_speed_ratio"] <= 1.0
    assert task["min_sigma"] <= task["sigma0"]
    # the closed loop completes experiment 1 with the paper's law: so does the path of its inverse
    assert task["law_inverse_ok"], task["law_inverse_reason"]
    assert task["law_inverse_min_margin"] >= s.controller.supervisor.min_joint_margin


def stretch(nu):
    """A push along world y on link 7's origin, the elbow bent 0.6 rad in the x-z plane, and the
    point moving at nu_d = nu [m/s] in the task frame's (u, v) plane (the x-z plane)."""
    q0 = [0.0, 0.3, 0.0, 0.6, 0.0, 0.0, 0.0]
    return {"robot.q0": q0, "human.link": 7, "human.point": [0.0, 0.0, 0.0], "human.direction": [0.0, 1.0, 0.0],
            "reference.nu_d": nu}


def _outward(s):
    """nu_d (in the task frame's u, v) that moves the point away from the shoulder at 0.04 m/s."""
    data = hfvc.RobotData(s.model)
    hfvc.compute_dynamics(s.model, data, s.q0, np.zeros(7))
    hfvc.compute_contact_kinematics(s.model, data, 7, [0.0, 0.0, 0.0])
    p = np.asarray(data.x_c)
    shoulder = np.array([0.0, 0.0, 0.31])  # the LWR4's joints 2 axis height (models/lwr4.urdf)
    _, R = hfvc.TaskFrame().update(np.asarray(s.touch_direction) * 10.0)
    R = np.asarray(R)
    radial = p - shoulder
    nu = R[:, :2].T @ radial
    return 0.04 * nu / np.linalg.norm(nu)


def test_a_path_that_stretches_the_elbow_straight_is_infeasible_and_its_reverse_is_not():
    s = hfvc.load(EXP1, stretch([0.0, 0.0]))
    nu = _outward(s)
    out = task_feasibility(hfvc.load(EXP1, stretch([float(v) for v in nu])))
    # 6.8 s at 0.04 m/s = 27 cm outward: the arm (0.4 + 0.39 m links) cannot reach it
    assert not out["feasible"]
    assert "would need" in out["reason"] or "off the path" in out["reason"], out["reason"]
    back = task_feasibility(hfvc.load(EXP1, stretch([float(v) for v in -0.5 * nu])))
    assert back["feasible"], back["reason"]


def test_a_posture_that_may_not_engage_is_infeasible_from_the_start():
    # every joint at 0: the arm stands straight up, and a point of link 7 cannot move vertically
    s = hfvc.load(EXP1, {"robot.q0": [0.0] * 7, "human.link": 7, "human.point": [0.0, 0.0, 0.0],
                         "human.direction": [0.0, 1.0, 0.0]})
    out = task_feasibility(s)
    assert not out["feasible"]
    assert out["sigma0"] < s.controller.supervisor.min_engage_sigma
    assert "may not engage" in out["reason"]
    assert out["min_sigma"] == pytest.approx(out["sigma0"])
