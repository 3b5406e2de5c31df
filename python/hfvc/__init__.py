"""hfvc: hybrid force/velocity control for physical human-robot collaboration.

The C++ library's stages with NumPy arrays in and out (RobotModel, RobotData,
compute_dynamics, compute_contact_kinematics, ResidualObserver, ForceEstimator, TaskFrame,
HybridController, Supervisor, and the whole Pipeline), their parameters (PipelineParams and
its nested structs: the attributes are the YAML keys' struct paths) and the scenario runner:

    import hfvc
    result = hfvc.run("experiments/exp1_link6_line.yaml", {"controller.control.k_f": "4"})
    result["metrics"]["rms_force_error"], result["log"]["F_norm"]

    params = hfvc.PipelineParams.defaults(7)
    params.supervisor.rest_time = 0.08                 # checked on assignment
    pipe = hfvc.Pipeline(model, params, dt=1e-3)
    out = pipe.update(q, dq, tau_msr, g_robot)         # a PipelineOutput: out.tau, out.mode, ...

Units and frames as in docs/conventions.md. Invalid input raises ValueError naming the key.
"""
import os
from pathlib import Path

from ._hfvc import (  # noqa: F401
    ContactStiffnessParams,
    ForceEstimator,
    ForceEstimatorParams,
    FrictionModelParams,
    HoldParams,
    HumanPartner,
    HybridController,
    HybridControllerParams,
    InputBounds,
    Pipeline,
    PipelineOutput,
    PipelineParams,
    ResidualObserverParams,
    ResultDir,
    SupervisorParams,
    TaskFrameParams,
    scenario_params,
    ResidualObserver,
    Supervisor,
    RobotData,
    RobotModel,
    Scenario,
    TaskFrame,
    compute_contact_kinematics,
    compute_dynamics,
    enum_names,
    log_column_names,
    load_scenario,
    run_scenario,
    sample_contact,
    source_dir,
)

MODES = ["idle", "engaged", "stopping", "hold", "fault"]


def repo_root_of(path):
    """The folder that a scenario's relative robot.urdf is looked up in after the scenario's own
    folder: the parent of its experiments/ folder if that holds models/, else the hfvc source tree
    this package was built from (as the CLI's), else the scenario's folder."""
    p = Path(os.path.abspath(path))  # as given (a symlink is not followed), as the C++ loader does
    guess = p.parent.parent if p.parent.name == "experiments" else p.parent
    if (guess / "models").is_dir():
        return str(guess)
    src = Path(source_dir)
    return str(src if (src / "models").is_dir() else p.parent)


def load(path, sets=None):
    """Loads a scenario file; `sets` maps keys to values as the CLI's --set key=value."""
    if sets is not None and not hasattr(sets, "items"):
        raise TypeError(f"sets: must be a mapping of keys to values, as {{'duration': 5}} (got {type(sets).__name__})")
    return load_scenario(str(path), {str(k): _set_text(v) for k, v in (sets or {}).items()}, repo_root_of(path))


def _set_text(v):
    """A --set value as text: a string as written; a number, a bool, or a list, tuple or NumPy
    array of them as YAML (so np.array([1., 2.]) is [1.0, 2.0], not '[1. 2.]')."""
    import numbers
    if isinstance(v, str):
        return v
    if hasattr(v, "tolist"):  # a NumPy array or scalar (np.True_ becomes True)
        v = v.tolist()
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_set_text(x) for x in v) + "]"
    if isinstance(v, numbers.Real):
        return repr(float(v)) if not isinstance(v, numbers.Integral) else str(int(v))
    return str(v)


def run(path, sets=None):
    """Loads and runs a scenario. Returns {log: {column: array}, metrics, events, wall_time, name}."""
    return run_scenario(load(path, sets))
