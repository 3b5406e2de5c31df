"""Every array argument of every bound callable is checked before C++ touches it (issue 12).

For each callable and each of its array arguments: the wrong shape, the wrong dtype and a NaN
raise ValueError naming the argument (the expected and the actual shape for a shape error);
the same values as a non-contiguous view, in Fortran order (transposed storage) or as a list
give exactly the result of the plain array. Pipeline.update is the one exception for values:
as in C++, a NaN or a contact on no link is a fault (mode "fault", zero torque, the stop reason
says which), never an exception in the control loop; its shapes and dtypes are checked alike.
Run by ctest (pytest_bindings); under ASan by scripts/test_sanitizers.sh when available.
"""
from pathlib import Path

import numpy as np
import pytest

import hfvc

ROOT = Path(__file__).resolve().parents[2]
URDF = str(ROOT / "models" / "lwr4.urdf")
EXP1 = ROOT / "experiments" / "exp1_link6_line.yaml"
Q0 = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])
DQ = np.array([0.1, -0.2, 0.05, 0.1, -0.1, 0.2, 0.05])
POINT = np.array([0.0, -0.065, 0.04])
MODEL = hfvc.RobotModel.from_urdf(URDF)


def ready_data():
    d = hfvc.RobotData(MODEL)
    hfvc.compute_dynamics(MODEL, d, Q0, DQ)
    hfvc.compute_contact_kinematics(MODEL, d, 6, POINT)
    return d


def frame_R():
    return hfvc.TaskFrame().update(np.array([3.0, 12.0, -2.0]))[1]


def controller_compute(**a):
    c = hfvc.HybridController(7, dt=1e-3, observer_rate=50.0)
    c.reset(Q0)
    return c.compute(ready_data(), a["q"], a["dq"], a["R"], a["F_hat"], 15.0, a["nu_d"], a["dnu_d"])


# name -> (call(**arrays) with fresh objects, {array argument: valid value})
CALLABLES = {
    "RobotModel.from_urdf": (lambda **a: hfvc.RobotModel.from_urdf(URDF, a["armature"]).n, {"armature": np.full(7, 0.01)}),
    "compute_dynamics": (lambda **a: (lambda d: (hfvc.compute_dynamics(MODEL, d, a["q"], a["dq"]), d.M)[1])(hfvc.RobotData(MODEL)),
                         {"q": Q0, "dq": DQ}),
    "compute_contact_kinematics": (
        lambda **a: (lambda d: (hfvc.compute_contact_kinematics(MODEL, d, 6, a["p_link"]), d.J_c)[1])(ready_data()),
        {"p_link": POINT}),
    "ResidualObserver": (lambda **a: hfvc.ResidualObserver(7, a["gain"], dt=1e-3).update(np.ones(7), np.ones(7), np.ones(7)),
                         {"gain": np.full(7, 50.0)}),
    "ResidualObserver.update": (lambda **a: hfvc.ResidualObserver(7, np.full(7, 50.0), dt=1e-3).update(a["p"], a["tau"], a["beta"]),
                                {"p": np.full(7, 0.1), "tau": np.full(7, 2.0), "beta": np.full(7, -1.0)}),
    "ForceEstimator.estimate": (lambda **a: hfvc.ForceEstimator(7).estimate(a["J_c"], a["r"])["F"],
                                {"J_c": ready_data().J_c, "r": np.linspace(-1, 1, 7)}),
    "TaskFrame.update": (lambda **a: hfvc.TaskFrame().update(a["F_hat"])[1], {"F_hat": np.array([3.0, 12.0, -2.0])}),
    "HybridController.reset": (lambda **a: (lambda c: (c.reset(a["q"]), c.compute(ready_data(), Q0, DQ, frame_R(),
                                                                                   np.array([3.0, 12.0, -2.0]), 15.0,
                                                                                   np.zeros(2), np.zeros(2)))[1])(
                                   hfvc.HybridController(7, dt=1e-3, observer_rate=50.0)), {"q": Q0}),
    "HybridController.compute": (controller_compute, {"q": Q0, "dq": DQ, "R": frame_R(), "F_hat": np.array([3.0, 12.0, -2.0]),
                                                      "nu_d": np.array([0.015, 0.03]), "dnu_d": np.zeros(2)}),
}

PIPELINE_ARRAYS = {"q": Q0, "dq": np.zeros(7), "tau_msr": np.zeros(7), "g_robot": np.zeros(7), "contact_point": POINT,
                   "nu_d": np.array([0.015, 0.03]), "dnu_d": np.zeros(2)}


def fields(out):
    """Every attribute of a PipelineOutput, as a dict."""
    return {k: getattr(out, k) for k in dir(out) if not k.startswith("_")}


def pipeline_update(**a):
    return fields(hfvc.Pipeline(MODEL, dt=1e-3).update(a["q"], a["dq"], a["tau_msr"], a["g_robot"], contact_link=6,
                                              contact_point=a["contact_point"], nu_d=a["nu_d"], dnu_d=a["dnu_d"]))


CALLABLES["Pipeline.update"] = (pipeline_update, PIPELINE_ARRAYS)

CASES = [(name, arg) for name, (_, args) in CALLABLES.items() for arg in args]


def call(name, **changed):
    f, args = CALLABLES[name]
    return f(**{**args, **changed})


def same(a, b):
    if a is None or b is None:
        return a is None and b is None
    if isinstance(a, dict):
        return all(same(a[k], b[k]) for k in a)
    if isinstance(a, tuple):
        return all(same(x, y) for x, y in zip(a, b))
    return np.array_equal(np.asarray(a), np.asarray(b)) or a == b


def wrong_shapes(v):
    v = np.asarray(v)
    yield np.zeros(v.size + 1) if v.ndim == 1 else np.zeros((v.shape[0], v.shape[1] + 1))
    yield np.zeros(max(v.size - 1, 0)) if v.ndim == 1 else np.zeros(v.shape[::-1]) if v.shape[0] != v.shape[1] else np.zeros((3, 4))
    yield np.zeros((1,) + v.shape)  # one dimension too many
    yield np.float64(1.0)  # a scalar


@pytest.mark.parametrize("name,arg", CASES)
def test_wrong_shape_is_a_value_error_naming_the_argument_and_both_shapes(name, arg):
    for bad in wrong_shapes(CALLABLES[name][1][arg]):
        with pytest.raises(ValueError) as e:
            call(name, **{arg: bad})
        msg = str(e.value)
        assert msg.startswith(arg + ":"), msg
        assert "expected shape" in msg and f"(got {tuple(np.shape(bad))})" in msg, msg


@pytest.mark.parametrize("name,arg", CASES)
@pytest.mark.parametrize("dtype", [np.complex128, np.bool_, object, "U4"])
def test_wrong_dtype_is_a_value_error(name, arg, dtype):
    v = np.asarray(CALLABLES[name][1][arg])
    bad = np.zeros(v.shape, dtype=dtype)
    with pytest.raises(ValueError, match=rf"^{arg}: expected a float array of shape"):
        call(name, **{arg: bad})


@pytest.mark.parametrize("name,arg", CASES)
def test_nan_is_a_value_error_except_in_the_pipeline(name, arg):
    v = np.array(CALLABLES[name][1][arg], dtype=float)
    v.flat[v.size // 2] = np.nan
    if name == "Pipeline.update":
        out = call(name, **{arg: v})
        assert out["mode"] == "fault" and not np.any(out["tau"]), out["mode"]
        assert out["stop_reason"] in ("non_finite", "invalid_contact"), out["stop_reason"]
        return
    with pytest.raises(ValueError, match=rf"^{arg}: must be finite"):
        call(name, **{arg: v})


@pytest.mark.parametrize("name,arg", CASES)
def test_other_layouts_of_valid_values_give_the_same_result(name, arg):
    v = np.array(CALLABLES[name][1][arg], dtype=float)
    expected = call(name)
    strided = np.zeros(v.shape + (2,))[..., 0]  # a non-contiguous view
    strided[...] = v
    assert not strided.flags.c_contiguous
    layouts = [strided, v.tolist(), v.astype(np.float32) if np.all(v.astype(np.float32) == v) else v,
               np.asfortranarray(v), v.T.copy().T]
    if v.ndim == 2:
        layouts.append(np.ascontiguousarray(v.T).T)  # the transpose of a C array: Fortran storage
    if np.all(v == np.round(v)):
        layouts.append(v.astype(np.int64))
    for layout in layouts:
        assert same(expected, call(name, **{arg: layout})), (name, arg, type(layout))


def test_size_mismatch_between_objects_is_an_error():
    panda = hfvc.RobotModel.from_urdf(str(ROOT / "models" / "panda.urdf"))
    with pytest.raises(ValueError, match="^data: was made for another RobotModel"):
        hfvc.compute_dynamics(panda, hfvc.RobotData(MODEL), Q0, DQ)  # same n, another model
    with pytest.raises(ValueError, match="^HybridController: made for 6 joints, given data for 7"):
        hfvc.HybridController(6, dt=1e-3, observer_rate=50.0).compute(ready_data(), np.zeros(6), np.zeros(6), frame_R(), np.ones(3), 15.0,
                                         np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match=r"^n: must be in \[3, 1000\]"):
        hfvc.ForceEstimator(2)
    for n in (0, -1):
        with pytest.raises(ValueError, match=r"^n: must be in \[1, 1000\]"):
            hfvc.HybridController(n)
        with pytest.raises(ValueError, match=r"^n: must be in \[1, 1000\]"):
            hfvc.ResidualObserver(n, [1.0])
    with pytest.raises(ValueError, match=r"^link: must be in \[1, 7\] \(got 9\)"):
        hfvc.compute_contact_kinematics(MODEL, hfvc.RobotData(MODEL), 9, POINT)


def test_pipeline_reports_an_out_of_range_link_with_its_own_reason():
    out = hfvc.Pipeline(MODEL, dt=1e-3).update(Q0, np.zeros(7), np.zeros(7), np.zeros(7), contact_link=9, contact_point=POINT)
    assert (out.mode, out.stop_reason) == ("fault", "invalid_contact")
    out = hfvc.Pipeline(MODEL, dt=1e-3).update(Q0, np.full(7, 1e155), np.zeros(7), np.zeros(7))  # the reviewer's case
    assert (out.mode, out.stop_reason) == ("fault", "implausible_input")
    assert np.all(np.isfinite(out.tau)) and not np.any(out.tau)


def test_finite_but_huge_jacobian_gives_a_clean_refusal():
    for _ in range(3):  # once gave uninitialised singular values
        e = hfvc.ForceEstimator(7).estimate(np.full((3, 7), 1e300), np.ones(7))
        assert e["rank"] == 0 and not np.any(e["F"]) and not np.any(e["sigma"])


def test_pipeline_reports_a_non_positive_desired_force_as_an_invalid_reference():
    out = hfvc.Pipeline(MODEL, dt=1e-3).update(Q0, np.zeros(7), np.zeros(7), np.zeros(7), F_d=0.0)
    assert (out.mode, out.stop_reason) == ("fault", "invalid_reference")


def test_supervisor_returns_the_stop_reason_of_the_same_step():
    sup = hfvc.Supervisor(dt=1e-3)
    for _ in range(5):
        sup.step(force=12.0)
    assert sup.step(force=80.01) == ("stopping", "over_force")
    with pytest.raises(ValueError, match="^force: must be a finite number"):
        sup.step(force=float("nan"))


def test_the_module_under_test_is_the_one_expected():
    """The sanitizer job stages an ASan build of the module; make sure that is what ran."""
    import os

    expected = os.environ.get("HFVC_EXPECT_MODULE")
    if expected:
        assert Path(hfvc.__file__).resolve().parent == Path(expected).resolve()
