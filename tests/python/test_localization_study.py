"""build/hfvc_localization_study (docs/method.md#proprioceptive-accuracy): the study's torque
cases set the residual's friction model, and bad flags are clear errors.

The FR3 scenarios are written for franky-sim, whose tau_J is taken before the joints' friction,
so they carry a friction model for the residual. The study's MuJoCo plant has link-side torque
sensors (the signal is after the friction): kept, that model counts the friction twice. Until
2026-12-19 it did, and the FR3 table of docs/method.md showed a median time to a fix of 148 ms
and a median error of 0.79 cm on link 6 (1000 contacts); with the link_side case's zero model,
19 ms and 0.22 cm.
"""
import os
import subprocess
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
STUDY = os.environ.get("HFVC_LOCALIZATION_STUDY", str(ROOT / "build" / "hfvc_localization_study"))
FR3 = str(ROOT / "experiments" / "fr3_link6_line.yaml")
# the realistic FR3 plant of docs/method.md's FR3 table
REALISTIC = ["plant.integrator=euler", "plant.substeps=1", "plant.viscous=[0.179,0.161,0.165,0.175,0.200,0.201,0.096]",
             "plant.coulomb=[1.147,1.146,1.147,1.147,0.768,0.444,0.318]", "plant.encoder_resolution=2.4e-6",
             "plant.encoder_noise=1.0e-6", "plant.torque_noise=0.05", "plant.mass_error=0.05",
             "plant.mass_error_links=[1,2,3,4,5,6,7]"]


def study(out, *args):
    return subprocess.run([STUDY, FR3, str(out), *args], capture_output=True, text=True, timeout=300)


FR3_FRICTION = ["controller.observer.friction.coulomb=[1.147,1.146,1.147,1.147,0.768,0.444,0.318]",
                "controller.observer.friction.viscous=[0.179,0.161,0.165,0.175,0.200,0.201,0.096]"]


def link6(tmp_path, name, extra=()):
    sets = [a for s in [*REALISTIC, *extra] for a in ("--set", s)]
    p = study(tmp_path / name, "--link", "6", "--contacts", "40", *sets)
    assert p.returncode == 0, p.stderr
    d = np.genfromtxt(tmp_path / name, delimiter=",", names=True, dtype=None, encoding="utf-8")
    valid = d["status"] == "valid"
    conv = np.where(np.isfinite(d["converge_time"]), d["converge_time"], np.inf)  # never: infinitely late
    return valid.mean(), np.median(d["error"][valid]), np.median(conv)


def test_link_side_torque_on_the_fr3_has_no_friction_model_in_the_residual(tmp_path):
    # 40 contacts on link 6, the same draws (seed 1), about 2 s each. Over 1000 contacts: fix
    # median 19 ms, error median 0.22 cm with no model; 148 ms and 0.79 cm with the scenario's
    # model. The bounds (0.5 cm, 50 ms: the goal) sit between the two.
    fixed, err, conv = link6(tmp_path, "none.csv")
    assert fixed >= 0.6 and err <= 0.005 and conv <= 0.05, (fixed, err, conv)
    # the scenario's model given back with --set (each term given is kept): the old study's result
    fixed, err, conv = link6(tmp_path, "twice.csv", FR3_FRICTION)
    assert err > 0.005 and conv > 0.05, (fixed, err, conv)


def test_bad_flags_are_named_errors(tmp_path):
    for args, message in [(["--link", "abc"], "--link: must be an integer in [1, 1000] (got 'abc')"),
                          (["--link", "9"], "--link: must be in [1, 7] (got 9)"),
                          (["--contacts", "0"], "--contacts: must be an integer"),
                          (["--contacts", "5x"], "got '5x'"),
                          (["--min-link", "-1"], "--min-link: must be an integer in [0, 1000]")]:
        p = study(tmp_path / "x.csv", *args)
        assert p.returncode == 1 and message in p.stderr, (args, p.stderr)
