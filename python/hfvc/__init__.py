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
)

MODES = ["idle", "engaged", "stopping", "hold", "fault"]


def repo_root_of(path):
    """The folder that scenario paths are relative to: the parent of its experiments/ folder."""
    p = Path(path).resolve()
    return str(p.parent.parent if p.parent.name == "experiments" else p.parent)


def load(path, sets=None):
    """Loads a scenario file; `sets` maps keys to values as the CLI's --set key=value."""
    return load_scenario(str(path), {k: str(v) for k, v in (sets or {}).items()}, repo_root_of(path))


def run(path, sets=None):
    """Loads and runs a scenario. Returns {log: {column: array}, metrics, events, wall_time, name}."""
    return run_scenario(load(path, sets))
