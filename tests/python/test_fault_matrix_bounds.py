"""scripts/fault_matrix.py: a row's own `bounds:` (experiments/faults.yaml, the slide rows) are
checked with the realistic ones, and a bound on a metric the run did not measure fails the row
instead of passing it unchecked. On a synthetic log: engaged from 1 s to the release, at rest."""
import importlib.util
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))
spec = importlib.util.spec_from_file_location("fault_matrix", ROOT / "scripts" / "fault_matrix.py")
fm = importlib.util.module_from_spec(spec)
spec.loader.exec_module(fm)


def log():
    t = np.arange(0.0, 10.0, 1e-3)
    state = np.where((t >= 1.0) & (t < 8.3), 1, 0)
    zeros = np.zeros_like(t)
    return {"t": t, "state": state, "F_norm": np.full_like(t, 10.0), "Fhat_norm": np.full_like(t, 10.0),
            "tau_ratio": np.full_like(t, 0.5), "stop_reason": zeros.astype(int), "engage_blocker": zeros.astype(int),
            "xc_dot_x": zeros, "xc_dot_y": zeros, "xc_dot_z": zeros}


def summary(**metrics):
    return {"events": {"t_release": 8.3}, "metrics": {k: {"value": v} for k, v in metrics.items()}}


ROW = {"name": "slide", "scenario": "exp1_link6_line_proprio",
       "bounds": {"rms_contact_point_error": {"op": "<=", "value": 0.01}}}


def test_a_row_bound_that_holds_completes():
    r = fm.evaluate(ROW, summary(rms_contact_point_error=0.005), log(), {})
    assert r["ok"] and r["outcome"] == "completed"


def test_a_row_bound_that_is_missed_fails_the_row_naming_it():
    r = fm.evaluate(ROW, summary(rms_contact_point_error=0.027), log(), {})
    assert not r["ok"] and r["outcome"] == "out of tolerance"
    assert "rms_contact_point_error = 0.027 (bound <= 0.01)" in r["why"]


def test_a_row_bound_on_a_metric_the_run_did_not_measure_fails():
    r = fm.evaluate(ROW, summary(rms_force_error=0.1), log(), {})
    assert not r["ok"]
    assert any("rms_contact_point_error: the run did not measure it" in c for c in r["checks"])
    # the realistic bounds keep their rule: one the run does not report is not checked
    r = fm.evaluate({"name": "plain", "scenario": "exp1_link6_line"}, summary(rms_force_error=0.1), log(),
                    {"circle_laps": {"op": ">=", "value": 3.5}})
    assert r["ok"]


def test_a_row_bound_adds_to_the_realistic_bound_on_the_same_key():
    realistic = {"rms_force_error": {"op": "<=", "value": 1.5}}
    looser = {"name": "loose", "scenario": "exp1_link6_line", "bounds": {"rms_force_error": {"op": "<=", "value": 5.0}}}
    r = fm.evaluate(looser, summary(rms_force_error=2.0), log(), realistic)
    assert not r["ok"] and "rms_force_error = 2 (bound <= 1.5)" in r["why"]
