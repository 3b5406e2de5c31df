"""`hfvc run --video` and `hfvc render` (scripts/render_video.py, docs/simulation.md#video).

A short run of experiment 1 (2.4 s: touch at 0.68 s, engaged from 0.88 s, released at 2.1 s) is
rendered once. The checks read the video back with ffprobe and ffmpeg, not with the renderer:
- it decodes as H.264 at 30 fps, with duration x fps frames;
- a frame while engaged shows the arm and the estimated-force arrow where they are: the joints
  (placed by Pinocchio from the logged true q) and the arrow's shaft (from the logged contact
  point and F_hat) are projected through the recorded camera with a pinhole model written here,
  and the decoded pixels there have the arm's and the arrow's colours;
- `hfvc render` on the result replaces only the video and keeps the folder an hfvc result, and a
  render that fails leaves the folder exactly as it was.
"""
import hashlib
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
CLI = os.environ.get("HFVC_CLI", str(ROOT / "build" / "hfvc"))
EXP1 = str(ROOT / "experiments" / "exp1_link6_line.yaml")
SHORT = ["--set", "duration=2.4", "--set", "human.t_release=2.1", "--set", "human.t_extra_push=2.0"]
DURATION, FPS = 2.4, 30


def cli(*args):
    return subprocess.run([CLI, *map(str, args)], capture_output=True, text=True)


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("video") / "exp1"
    p = cli("run", EXP1, "--out", out, "--video", *SHORT)
    assert p.returncode == 0, p.stderr
    return out


def probe(video):
    p = subprocess.run(["ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0", "-show_entries",
                        "stream=codec_name,width,height,r_frame_rate,pix_fmt,nb_read_frames", "-of", "json", str(video)],
                       capture_output=True, text=True, check=True)
    return json.loads(p.stdout)["streams"][0]


def decode_frame(video, n, width, height):
    p = subprocess.run(["ffmpeg", "-v", "error", "-i", str(video), "-vf", f"select=eq(n\\,{n})", "-vsync", "0",
                        "-frames:v", "1", "-f", "rawvideo", "-pix_fmt", "rgb24", "-"], capture_output=True, check=True)
    return np.frombuffer(p.stdout, dtype=np.uint8).reshape(height, width, 3).astype(int)


def project(view, height, p):
    """Pixel (column, row from the top) of world point p, through the OpenGL camera the renderer
    recorded: a pinhole with the near-plane frustum, its width from the viewport's aspect when
    frustum_width is 0 (as mjr_render does)."""
    c = view["gl_camera"]
    pos, fwd, up = (np.array(c[k]) for k in ("pos", "forward", "up"))
    right = np.cross(fwd, up)
    d = np.asarray(p) - pos
    z = d @ fwd
    assert z > 0, "behind the camera"
    x, y = c["frustum_near"] * (d @ right) / z, c["frustum_near"] * (d @ up) / z
    vx, vy, vw, vh = view["viewport_xywh_from_bottom"]
    half_h = 0.5 * (c["frustum_top"] - c["frustum_bottom"])
    half_w = c["frustum_width"] or half_h * vw / vh
    xn = (x - c["frustum_center"]) / half_w
    yn = (y - 0.5 * (c["frustum_top"] + c["frustum_bottom"])) / half_h
    return vx + 0.5 * (xn + 1) * vw, height - (vy + 0.5 * (yn + 1) * vh)


def near(img, col, row, radius, is_colour):
    h, w, _ = img.shape
    assert 0 <= col < w and 0 <= row < h, f"({col:.0f}, {row:.0f}) is outside the {w}x{h} frame"
    r0, r1 = max(0, int(row) - radius), min(h, int(row) + radius + 1)
    c0, c1 = max(0, int(col) - radius), min(w, int(col) + radius + 1)
    return bool(is_colour(img[r0:r1, c0:c1].reshape(-1, 3)).any())


def orange(px):  # the estimated force, (1, 0.45, 0) emissive: about (254, 180, 7) after H.264
    r, g, b = px[:, 0], px[:, 1], px[:, 2]  # (the yellow trail is about (255, 230, 25), the hand pink)
    return (r > 200) & (g > 90) & (g < 210) & (b < 70) & (r - g > 45)


def arm_grey(px):  # the arm's (0.78, 0.8, 0.84) under the lights: bright and unsaturated
    r, g, b = px[:, 0], px[:, 1], px[:, 2]
    return (np.maximum(np.maximum(r, g), b) - np.minimum(np.minimum(r, g), b) < 30) & (g > 95)


def load_log(out):
    rec = np.load(out / "log.npy")
    return {k: rec[k] for k in rec.dtype.names}


def test_the_video_decodes_with_duration_times_fps_frames(result):
    s = probe(result / "run.mp4")
    meta = json.loads((result / "video.json").read_text())
    assert s["codec_name"] == "h264" and s["pix_fmt"] == "yuv420p" and s["r_frame_rate"] == f"{FPS}/1"
    assert int(s["nb_read_frames"]) == round(DURATION * FPS) == meta["frames"]
    assert (s["width"], s["height"]) == (meta["width"], meta["height"])
    assert (result / "paper_comparison.png").stat().st_size > 10_000
    names = (result / ".hfvc-result").read_text().split("\n")[1:]
    assert {"run.mp4", "video.json", "paper_comparison.png"} <= set(names)


def test_a_frame_while_engaged_shows_the_arm_and_the_force_arrow(result):
    import pinocchio as pin

    meta = json.loads((result / "video.json").read_text())
    summary = json.loads((result / "summary.json").read_text())
    log = load_log(result)
    frame = 54  # t = 1.8 s
    i = np.searchsorted(log["t"], frame / FPS + 1e-9, side="right") - 1
    assert log["state"][i] == 1, "engaged"  # hfvc::Mode::kEngaged
    img = decode_frame(result / "run.mp4", frame, meta["width"], meta["height"])
    view = meta["views"][0]

    # the arm: every joint origin from Pinocchio, at the logged true q
    model = pin.buildModelFromUrdf(summary["robot_urdf"])
    data = model.createData()
    q = np.array([log[f"q_true{j}"][i] for j in range(1, model.nq + 1)])
    pin.forwardKinematics(model, data, q)
    joints = [data.oMi[j].translation for j in range(1, model.njoints)]
    on_arm = [near(img, *project(view, meta["height"], p), 4, arm_grey) for p in joints]
    assert sum(on_arm) >= len(joints) - 2, on_arm  # the hand or an arrow may hide up to two
    # and the classifier is not true everywhere: the arm covers a part of the frame only
    share = arm_grey(img.reshape(-1, 3)).mean()
    assert 0.02 < share < 0.4, share

    # the estimated force: an arrow whose tip is at the contact point; its shaft, outside the
    # hand (the outer 55 % of its length), has the arrow's colour
    x = np.array([log[f"xc_hat_{c}"][i] for c in "xyz"])
    F = np.array([log[f"Fhat_{c}"][i] for c in "xyz"])
    assert np.linalg.norm(F) > 10
    shaft = [x - s * meta["force_scale_m_per_N"] * F for s in np.linspace(0.4, 0.95, 12)]
    hits = [near(img, *project(view, meta["height"], p), 3, orange) for p in shaft]
    assert sum(hits) >= 10, hits
    # its length is |F_hat| x force_scale: just beyond the tail there is no orange
    beyond = [x - s * meta["force_scale_m_per_N"] * F for s in (1.12, 1.2, 1.3)]
    assert not any(near(img, *project(view, meta["height"], p), 2, orange) for p in beyond)
    # ... and nowhere far from it (only the arrow is orange)
    ys, xs = np.nonzero(orange(img.reshape(-1, 3)).reshape(img.shape[:2]))
    tip = np.array(project(view, meta["height"], x))
    tail = np.array(project(view, meta["height"], x - meta["force_scale_m_per_N"] * F))
    reach = np.linalg.norm(tail - tip) + 15
    assert np.all(np.hypot(xs - tip[0], ys - tip[1]) < reach)


def decode_frames(video, first, last, width, height):
    p = subprocess.run(["ffmpeg", "-v", "error", "-i", str(video), "-vf", f"select=between(n\\,{first}\\,{last})",
                        "-vsync", "0", "-f", "rawvideo", "-pix_fmt", "rgb24", "-"], capture_output=True, check=True)
    return np.frombuffer(p.stdout, dtype=np.uint8).reshape(-1, height, width, 3).astype(int)


def test_each_frame_shows_its_own_instant_of_the_log(result):
    """While |F_hat| rises after the touch (0 to 15 N in about 0.4 s), the arrow's tail moves by
    about a centimetre a frame. In every frame of the rise with |F_hat| >= 6 N, the arrow ends
    where that frame's own log row puts it: orange at 90 % of its length, none at 115 %. The same
    check against the row 3 frames (0.1 s) earlier fails on most of these frames: it tells frames apart."""
    meta = json.loads((result / "video.json").read_text())
    summary = json.loads((result / "summary.json").read_text())
    log = load_log(result)
    view, k = meta["views"][0], meta["force_scale_m_per_N"]
    t_touch = summary["events"]["t_touch"]

    def row(frame):
        return np.searchsorted(log["t"], frame / FPS + 1e-9, side="right") - 1

    frames = [f for f in range(int(t_touch * FPS), int((t_touch + 0.6) * FPS))
              if 6.0 <= log["Fhat_norm"][row(f)] and log["state"][row(f)] in (0, 1)]
    assert len(frames) >= 5, frames
    imgs = decode_frames(result / "run.mp4", frames[0], frames[-1], meta["width"], meta["height"])

    def ends_there(img, i):
        x = np.array([log[f"xc_hat_{c}"][i] for c in "xyz"])
        if not np.all(np.isfinite(x)):
            x = np.array([log[f"xc_{c}"][i] for c in "xyz"])
        F = np.array([log[f"Fhat_{c}"][i] for c in "xyz"])
        inside = near(img, *project(view, meta["height"], x - 0.9 * k * F), 3, orange)
        beyond = near(img, *project(view, meta["height"], x - 1.15 * k * F), 2, orange)
        return inside and not beyond

    own = [ends_there(imgs[f - frames[0]], row(f)) for f in frames]
    assert sum(own) >= 0.9 * len(own), own
    shifted = [ends_there(imgs[f - frames[0]], row(f - 3)) for f in frames]
    assert sum(shifted) <= 0.5 * len(shifted), shifted


def sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_render_replaces_only_the_video(result, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(result, out)
    before = {f.name: sha(f) for f in out.iterdir() if f.name not in ("run.mp4", "video.json", ".hfvc-result")}
    p = cli("render", out, "--views", "2")
    assert p.returncode == 0, p.stderr
    after = {f.name: sha(f) for f in out.iterdir() if f.name not in ("run.mp4", "video.json", ".hfvc-result")}
    assert after == before
    s = probe(out / "run.mp4")
    assert s["width"] == 2 * json.loads((result / "video.json").read_text())["width"]
    assert int(s["nb_read_frames"]) == round(DURATION * FPS)
    assert sorted(x.name for x in tmp_path.iterdir()) == ["copy"]  # no temporary left
    # still an hfvc result: a later run replaces it
    assert cli("run", EXP1, "--out", out, "--no-plots", *SHORT).returncode == 0
    assert not (out / "run.mp4").exists()


def test_a_failed_render_leaves_the_folder_as_it_was(result, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(result, out)
    summary = json.loads((out / "summary.json").read_text())
    del summary["robot_urdf"]  # as written by an older hfvc
    (out / "summary.json").write_text(json.dumps(summary))
    before = {f.name: sha(f) for f in out.iterdir()}
    p = cli("render", out)
    assert p.returncode == 1 and "robot_urdf" in p.stderr, p.stderr
    assert {f.name: sha(f) for f in out.iterdir()} == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["copy"]


def test_render_refuses_a_folder_hfvc_did_not_write(tmp_path):
    (tmp_path / "notes.txt").write_text("keep me")
    p = cli("render", tmp_path)
    assert p.returncode == 2 and "not an hfvc result" in p.stderr, p.stderr
    assert [x.name for x in tmp_path.iterdir()] == ["notes.txt"]
    assert (tmp_path / "notes.txt").read_text() == "keep me"


@pytest.mark.parametrize("args, message", [
    (["run", EXP1, "--out", "X", "--video", "--views", "3"], "--views must be 1 or 2 (got '3')"),
    (["run", EXP1, "--out", "X", "--views", "2"], "--views needs --video"),
])
def test_bad_video_options_are_refused(tmp_path, args, message):
    p = subprocess.run([CLI, *args], capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 2 and message in p.stderr, p.stderr
    assert list(tmp_path.iterdir()) == []


def test_the_renderer_refuses_bad_options_and_never_overwrites(result, tmp_path):
    script = [str(ROOT / ".venv" / "bin" / "python"), str(ROOT / "scripts" / "render_video.py"), str(result)]
    for extra, message in ((["--fps", "0"], "--fps must be in [1, 240] (got 0)"),
                           (["--width", "961"], "must be even"),
                           (["--force-scale", "nan"], "--force-scale must be in (0, 1] m/N (got nan)")):
        p = subprocess.run([*script, "--to", str(tmp_path), *extra], capture_output=True, text=True)
        assert p.returncode != 0 and message in p.stderr, p.stderr
    (tmp_path / "run.mp4").write_text("mine")
    p = subprocess.run([*script, "--to", str(tmp_path)], capture_output=True, text=True)
    assert p.returncode != 0 and "never overwrites" in p.stderr
    assert (tmp_path / "run.mp4").read_text() == "mine"
