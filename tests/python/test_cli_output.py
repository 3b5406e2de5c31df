"""`hfvc run --out DIR` never loses a file that hfvc did not write (docs/simulation.md#output-folder),
and summary.json is valid JSON whatever the scenario's name. Each case has a precious file beside
or inside DIR and checks it afterwards. (The C++ rules themselves: tests/test_result_dir.cpp.)
"""
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
CLI = os.environ.get("HFVC_CLI", str(ROOT / "build" / "hfvc"))
EXP1 = str(ROOT / "experiments" / "exp1_link6_line.yaml")


def run(out, *extra, cwd=None):
    return subprocess.run([CLI, "run", EXP1, "--out", str(out), "--no-plots", *extra], cwd=cwd, capture_output=True,
                          text=True)


@pytest.fixture
def home(tmp_path):
    (tmp_path / "precious.txt").write_text("keep me")
    yield tmp_path
    assert (tmp_path / "precious.txt").read_text() == "keep me"


def test_trailing_slash_replaces_an_earlier_result_and_nothing_else(home):
    assert run(home / "res").returncode == 0
    first = (home / "res" / "summary.json").read_text()
    p = run(str(home / "res") + "/", "--set", "human.stiffness=600")
    assert p.returncode == 0, p.stderr
    assert (home / "res" / "summary.json").read_text() != first
    assert sorted(x.name for x in home.iterdir()) == ["precious.txt", "res"]  # no temporary left


@pytest.mark.parametrize("where", [".", "./", ".."])
def test_the_current_folder_and_its_parent_are_refused(home, where):
    work = home / "work"
    work.mkdir()
    (work / "mine.txt").write_text("mine")
    (work / "sub").mkdir()
    p = run(where, cwd=work)
    assert p.returncode == 1
    assert "hfvc would not replace it" in p.stderr and str(home) in p.stderr, p.stderr
    assert (work / "mine.txt").read_text() == "mine" and (work / "sub").is_dir()
    assert sorted(x.name for x in work.iterdir()) == ["mine.txt", "sub"]


def test_someone_elses_folder_and_a_symlink_to_it_are_refused(home):
    data = home / "data"
    data.mkdir()
    (data / "mine.txt").write_text("mine")
    (home / "link").symlink_to(data)
    for out in (data, str(data) + "/", home / "link"):
        p = run(out)
        assert p.returncode == 1 and "is not an hfvc result" in p.stderr and str(data) in p.stderr, p.stderr
    assert sorted(x.name for x in data.iterdir()) == ["mine.txt"]


def test_a_symlink_to_an_earlier_result_writes_through_it(home):
    assert run(home / "real").returncode == 0
    (home / "link").symlink_to(home / "real")
    assert run(home / "link").returncode == 0
    assert (home / "link").is_symlink() and (home / "real" / "summary.json").exists()


def test_a_read_only_folder_gives_a_clear_error(home):
    ro = home / "ro"
    ro.mkdir()
    (ro / "mine.txt").write_text("mine")
    ro.chmod(0o555)
    try:
        p = run(ro / "res")
        assert p.returncode == 1 and "read-only" in p.stderr and str(ro) in p.stderr, p.stderr
        assert sorted(x.name for x in ro.iterdir()) == ["mine.txt"]
    finally:
        ro.chmod(0o755)


def test_a_killed_run_leaves_the_earlier_result_and_its_temporary_which_the_next_run_removes(home):
    assert run(home / "res").returncode == 0
    before = (home / "res" / "summary.json").read_text()
    proc = subprocess.Popen([CLI, "run", EXP1, "--out", str(home / "res"), "--no-plots", "--set", "duration=300",
                             "--set", "log.decimation=10"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    partial = home / f".res.hfvc-partial-{proc.pid}"
    deadline = time.time() + 30
    while not (partial / "log.npy").exists() and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert (home / "res" / "summary.json").read_text() == before  # the earlier result is intact
    assert partial.is_dir()  # the temporary says what it is
    assert sorted(x.name for x in home.iterdir()) == [partial.name, "precious.txt", "res"]
    assert run(home / "res").returncode == 0
    assert sorted(x.name for x in home.iterdir()) == ["precious.txt", "res"]  # stale temporary removed


def test_a_run_that_fails_halfway_leaves_the_earlier_result(home):
    assert run(home / "res").returncode == 0
    before = (home / "res" / "summary.json").read_text()
    # the plotting step fails after the simulation and the log are written: a matplotlib that
    # cannot be imported (PYTHONPATH reaches the plotting script the CLI starts)
    fake = home.parent / (home.name + "_fake_mpl")
    (fake / "matplotlib").mkdir(parents=True)
    (fake / "matplotlib" / "__init__.py").write_text("raise ImportError('no plotting here')\n")
    p = subprocess.run([CLI, "run", EXP1, "--out", str(home / "res")], capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": str(fake)})
    assert p.returncode == 1 and "plotting failed" in p.stderr, p.stderr
    assert (home / "res" / "summary.json").read_text() == before
    assert sorted(x.name for x in home.iterdir()) == ["precious.txt", "res"]


@pytest.mark.parametrize("name", ["x$(rm precious.txt)", "x`rm precious.txt`", 'q"d', "a b\\c $HOME"])
def test_no_folder_name_reaches_a_shell(home, name):
    """The plotting step is started with an argument vector, never through a shell."""
    p = subprocess.run([CLI, "run", EXP1, "--out", name], cwd=home, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert (home / name / "path_3d.png").stat().st_size > 0
    assert sorted(x.name for x in home.iterdir()) == sorted(["precious.txt", name])


def test_summary_json_is_valid_whatever_the_name(home):
    name = 'a"b\\c\n\u00e9'
    p = subprocess.run([CLI, "run", EXP1, "--out", str(home / "res"), "--set", f"name={json.dumps(name)}"],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr  # with the plots, which read summary.json
    s = json.loads((home / "res" / "summary.json").read_text())
    assert s["scenario"] == name
    assert set(s["metrics"]) >= {"rms_force_error", "path_slope_error"}
    assert (home / "res" / "residual_force_velocity.png").stat().st_size > 0


def test_streamed_log_equals_the_in_memory_one(home):
    import hfvc

    assert run(home / "res", "--log", "both").returncode == 0
    npy = np.load(home / "res" / "log.npy")
    mem = hfvc.run(EXP1)["log"]
    assert len(npy) == len(mem["t"])
    for k in ("t", "q3", "tau5", "F_norm", "Fhat_norm", "state"):
        np.testing.assert_array_equal(npy[k], mem[k])
    header = (home / "res" / "log.csv").read_text().splitlines()[0].split(",")
    assert header == list(npy.dtype.names)


def test_a_log_that_would_not_fit_on_the_disk_is_refused_before_the_run(home):
    small = home / "small"
    small.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(small)], capture_output=True).returncode:
        pytest.skip("cannot mount a small tmpfs here (needs root)")
    try:
        t0 = time.time()
        p = run(small / "res", "--set", "duration=60")
        assert p.returncode == 1 and "would need about" in p.stderr and "GB free" in p.stderr, p.stderr
        assert time.time() - t0 < 5  # refused before simulating
        assert list(small.iterdir()) == []
    finally:
        subprocess.run(["umount", str(small)])


def cli(*args):
    return subprocess.run([CLI, *args], capture_output=True, text=True)


@pytest.mark.parametrize("flag", [["--help"], ["-h"], ["help"], ["help", "run"], ["run", "--help"],
                                  ["validate", EXP1, "-h"], ["params", "--help"]])
def test_help_prints_the_usage_and_succeeds(flag):
    p = cli(*flag)
    assert p.returncode == 0 and p.stdout.startswith("usage: hfvc run") and p.stderr == "", (p.returncode, p.stderr)


@pytest.mark.parametrize("args, message", [
    (["runn", EXP1], "unknown command 'runn'"),
    (["validate", EXP1, "--out", "somewhere"], "validate takes a scenario and --set only"),
    (["validate", EXP1, "--no-plots"], "validate takes a scenario and --set only"),
    (["params", EXP1], "params takes no arguments"),
    (["render"], "render needs the folder of an earlier run"),
    (["render", "somewhere", "--set", "a=1"], "render takes a folder and --views only"),
    (["render", "somewhere", "--no-plots"], "render takes a folder and --views only"),
    (["run"], "run needs a scenario"),
    (["validate"], "validate needs a scenario"),
])
def test_options_of_another_command_are_refused_not_ignored(home, args, message):
    p = cli(*args)
    assert p.returncode == 2 and message in p.stderr and "usage:" in p.stderr, p.stderr
    assert not (Path.cwd() / "somewhere").exists()


def test_a_run_too_short_for_the_metric_window_says_why_its_metrics_are_nan(home):
    p = run(home / "short", "--set", "duration=1.3", "--set", "human.t_release=1.15", "--set", "human.t_extra_push=1.05")
    assert p.returncode == 0, p.stderr
    assert "rms_force_error = nan" in p.stdout and "window_samples = 0" in p.stdout
    assert "(the window metrics are nan: no sample from engagement + 1 s to the extra push at human.t_extra_push = 1.05 s)" in p.stdout


def test_an_option_value_that_looks_like_help_is_a_value_not_a_help_request(home):
    p = run(home / "-h", "--set", "duration=1.3", "--set", "human.t_release=1.15", "--set", "human.t_extra_push=1.05")
    assert p.returncode == 0 and "usage:" not in p.stdout, (p.returncode, p.stderr)
    assert (home / "-h" / "summary.json").exists()
