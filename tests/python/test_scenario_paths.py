"""hfvc.load: where a relative robot.urdf is found, and how `sets` values become --set text.

A relative robot.urdf is looked up beside the scenario file, then in the repository (models/...),
from the CLI and from Python alike (found in review: the two used to resolve it differently, so a
scenario beside its own URDF loaded in Python and not in the CLI, and a copy of a shipped
experiment elsewhere loaded in the CLI and not in Python).
"""
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import hfvc

ROOT = Path(__file__).resolve().parents[2]
CLI = os.path.abspath(os.environ.get("HFVC_CLI", str(ROOT / "build" / "hfvc")))
EXP1 = ROOT / "experiments" / "exp1_link6_line.yaml"


def validate(path):
    return subprocess.run([CLI, "validate", str(path)], capture_output=True, text=True, timeout=60)


def test_a_urdf_beside_the_scenario_is_found_by_both(tmp_path):
    shutil.copy(ROOT / "models" / "lwr4.urdf", tmp_path / "my_robot.urdf")
    text = EXP1.read_text().replace("models/lwr4.urdf", "my_robot.urdf")
    assert "my_robot.urdf" in text
    (tmp_path / "scen.yaml").write_text(text)
    assert Path(hfvc.load(tmp_path / "scen.yaml").urdf) == tmp_path / "my_robot.urdf"
    p = validate(tmp_path / "scen.yaml")
    assert p.returncode == 0, p.stderr


def test_a_relative_scenario_path_finds_the_urdf_beside_it(tmp_path, monkeypatch):
    (tmp_path / "a").mkdir()
    shutil.copy(ROOT / "models" / "lwr4.urdf", tmp_path / "a" / "mine.urdf")
    (tmp_path / "a" / "s.yaml").write_text(EXP1.read_text().replace("models/lwr4.urdf", "mine.urdf"))
    monkeypatch.chdir(tmp_path)
    assert Path(hfvc.load("a/s.yaml").urdf) == tmp_path / "a" / "mine.urdf"
    p = subprocess.run([CLI, "validate", "a/s.yaml"], capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert p.returncode == 0, p.stderr


def test_a_copy_of_a_shipped_experiment_elsewhere_finds_the_repositorys_model(tmp_path):
    shutil.copy(EXP1, tmp_path / "copy.yaml")
    assert Path(hfvc.load(tmp_path / "copy.yaml").urdf).resolve() == (ROOT / "models" / "lwr4.urdf").resolve()
    p = validate(tmp_path / "copy.yaml")
    assert p.returncode == 0, p.stderr


def test_sets_values_are_written_as_yaml():
    s = hfvc.load(EXP1, {"reference.nu_d": np.array([0.01, 0.02]), "duration": np.float64(9.0),
                         "controller.control.K_nu": (50, 50)})
    assert s.duration == 9.0 and list(s.reference_nu_d) == [0.01, 0.02]
    assert hfvc.load(EXP1, {"controller.robot_compensates_gravity": np.True_}) is not None
    with pytest.raises(TypeError, match=r"sets: must be a mapping"):
        hfvc.load(EXP1, ["duration=3"])


def test_a_folder_and_an_empty_map_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match=r"is a folder, not a scenario file"):
        hfvc.load(tmp_path)
    with pytest.raises(ValueError, match=r"^duration: must be a number \(got \{\}\)"):
        hfvc.load(EXP1, {"duration": "{}"})
