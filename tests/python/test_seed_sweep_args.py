"""scripts/seed_sweep.py --set: a variant of the law for every case. A bad key or value is refused
before any run, with the library's message (the key, the allowed values, what was given)."""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = str(ROOT / "scripts" / "seed_sweep.py")


def run(*args):
    return subprocess.run([sys.executable, SCRIPT, *args], capture_output=True, text=True, timeout=300)


def test_a_bad_value_is_refused_before_any_run_with_the_key_and_the_allowed_values():
    r = run("--seeds", "1", "--set", "controller.control.posture_projection=sideways")
    assert r.returncode != 0
    assert "controller.control.posture_projection" in r.stderr
    assert "dynamic | kinematic" in r.stderr and "sideways" in r.stderr
    assert "passed" not in r.stdout  # no run started


def test_a_set_without_a_value_a_seed_and_a_bad_seed_count_are_refused():
    r = run("--seeds", "1", "--set", "controller.control.K_JL")
    assert r.returncode != 0 and "KEY=VALUE" in r.stderr and "controller.control.K_JL" in r.stderr
    r = run("--seeds", "1", "--set", "camera.seed=3")
    assert r.returncode != 0 and "camera.seed" in r.stderr and "the sweep's own" in r.stderr
    r = run("--seeds", "0")
    assert r.returncode != 0 and "--seeds must be >= 1 (got 0)" in r.stderr


def test_a_value_is_read_as_hfvc_run_reads_it():  # as written: YAML 1.1 in Python would read 0x10 as 16
    r = run("--seeds", "1", "--set", "controller.control.K_JL=0x10")
    assert r.returncode != 0 and "controller.control.K_JL" in r.stderr, r.stderr


def test_a_variant_runs_every_case_and_is_named_in_the_table():
    r = run("--seeds", "1", "--workers", "2", "--set", "controller.control.posture_projection=kinematic")
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "--set controller.control.posture_projection=kinematic" in r.stdout.splitlines()[0]
    assert " 0 failed" in r.stdout


def test_a_key_a_case_sets_itself_keeps_the_case_value_and_the_table_says_so():
    r = run("--seeds", "1", "--workers", "2", "--set", "human.stiffness=800")
    assert "(exp1 stiff hand 5000 N/m keeps its own human.stiffness=5000)" in r.stdout, r.stdout[:3000]


def test_an_unknown_case_is_refused_naming_the_cases():
    r = run("--seeds", "1", "--case", "exp3")
    assert r.returncode != 0
    assert "--case must be one of exp1_link6_line, exp2_link7_circle" in r.stderr and "(got 'exp3')" in r.stderr
    assert "passed" not in r.stdout
