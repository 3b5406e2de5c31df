#!/usr/bin/env python3
"""Renders an hfvc run as a video: the logged TRUE joint positions replayed in a MuJoCo scene of
the robot, with the hand, the estimated and the true force, the task frame, the contact path
and the state drawn on it (docs/simulation.md#video).

usage: render_video.py RUN_DIR --to DIR [--views 1|2] [--fps 30] [--width 960] [--height 720]
                       [--force-scale 0.015] [--msaa 0]

Reads RUN_DIR/log.npy (or log.csv) and RUN_DIR/summary.json; writes DIR/run.mp4 (H.264, yuv420p)
and DIR/video.json (the frame count, the cameras, the colours, the render time). DIR must exist
and hold neither file: this script never overwrites. Users call `hfvc run ... --video` or
`hfvc render RUN_DIR`, which write through hfvc's output-folder rules.

Rendering is offscreen, through MuJoCo's renderer on a software OpenGL: Mesa's EGL (llvmpipe) by
default, or OSMesa with MUJOCO_GL=osmesa. No GPU and no display are needed. Encoding is Debian's
ffmpeg (libx264).
"""
import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported
GL_BACKENDS = ("egl", "osmesa", "glfw")
if os.environ["MUJOCO_GL"] not in GL_BACKENDS:
    sys.exit(f"render_video: MUJOCO_GL must be one of {', '.join(GL_BACKENDS)} (got '{os.environ['MUJOCO_GL']}'); "
             "egl (Mesa's software EGL, the default) needs no GPU and no display")
if os.environ["MUJOCO_GL"] in ("egl", "osmesa"):
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from plot_run import load_log  # noqa: E402

# Colours (RGBA). The estimated force is drawn emissive so that its pixels keep their colour
# under the lights: tests/video/test_video.py finds them by colour.
COLORS = {
    "F_hat": [1.0, 0.45, 0.0, 1.0],   # orange: the estimated force, thick
    "F_true": [0.85, 0.1, 0.85, 1.0],  # magenta: the true force, thin
    "u": [0.9, 0.1, 0.1, 1.0],         # task frame: u red, v green, w blue
    "v": [0.1, 0.8, 0.1, 1.0],
    "w": [0.15, 0.3, 1.0, 1.0],
    "trail": [1.0, 0.9, 0.1, 1.0],     # yellow: the true contact path while engaged
    "hand": [0.95, 0.75, 0.6, 0.45],   # translucent skin: the hand
    "arm": [0.78, 0.8, 0.84, 1.0],
}


def fail(msg):
    sys.exit(f"render_video: {msg}")


def build_model(urdf):
    """The robot of the URDF (its collision primitives, as the plant simulates them), on a floor
    with lights and a gradient sky."""
    # Through MJCF: a spec parsed from a URDF dropped the textures and geoms added to it at
    # compile (MuJoCo 4.0.0, seen here); the same spec re-read from its MJCF keeps them.
    spec = mujoco.MjSpec.from_string(mujoco.MjSpec.from_file(str(urdf)).to_xml())
    for g in spec.geoms:
        g.rgba = COLORS["arm"]
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     rgb1=[0.25, 0.32, 0.42], rgb2=[0.05, 0.06, 0.09], width=256, height=256)
    spec.add_texture(name="floor", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                     rgb1=[0.22, 0.24, 0.27], rgb2=[0.3, 0.32, 0.35], width=256, height=256)
    mat = spec.add_material(name="floor")
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "floor"
    mat.texrepeat = [8, 8]
    mat.reflectance = 0.0
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.05], material="floor",
                            contype=0, conaffinity=0)
    # no shadows, no reflections: with a software OpenGL they triple the time per frame
    spec.worldbody.add_light(pos=[1.5, -1.5, 3.0], dir=[-0.45, 0.45, -0.77], diffuse=[0.7, 0.7, 0.7],
                             castshadow=False)
    spec.worldbody.add_light(pos=[-1.5, 1.0, 2.5], dir=[0.5, -0.33, -0.8], diffuse=[0.4, 0.4, 0.4],
                             castshadow=False)
    model = spec.compile()
    model.vis.headlight.ambient[:] = [0.25, 0.25, 0.25]
    model.vis.headlight.diffuse[:] = [0.5, 0.5, 0.5]
    return model


def vec(log, prefix, i):
    return np.array([log[f"{prefix}{c}"][i] for c in "xyz"], dtype=float)


def frame_rows(t, duration, fps):
    """Row of the log shown in each frame: the last row at or before k/fps."""
    n = int(round(duration * fps))
    times = np.arange(n) / fps
    rows = np.clip(np.searchsorted(t, times + 1e-9, side="right") - 1, 0, len(t) - 1)
    return times, rows


def set_q(model, data, log, i, n):
    data.qpos[:n] = [log[f"q_true{j}"][i] for j in range(1, n + 1)]
    mujoco.mj_kinematics(model, data)


def cameras(model, data, log, rows, n, views):
    """Free cameras that frame the arm over the whole run: the look-at point is the middle of
    the bodies' and the contact's bounding box, the distance fits its extent in the field of
    view. The main view looks across the mean push at 50 deg, so that both the arrows and the
    motion plane show (each at about 3/4 of its size);
    the second ("plane") looks along the push, at the motion plane face-on (the paper's Figs. 4a
    and 8a)."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    robot = model.geom_type != mujoco.mjtGeom.mjGEOM_PLANE
    for i in rows[:: max(1, len(rows) // 60)]:
        set_q(model, data, log, i, n)
        # every geom of the robot with its bounding sphere (the base included), and the contact
        r = model.geom_rbound[robot][:, None]
        lo = np.minimum(lo, (data.geom_xpos[robot] - r).min(axis=0))
        hi = np.maximum(hi, (data.geom_xpos[robot] + r).max(axis=0))
        xc = vec(log, "xc_", i)
        if np.all(np.isfinite(xc)):
            lo, hi = np.minimum(lo, xc - 0.1), np.maximum(hi, xc + 0.1)
    center = 0.5 * (lo + hi)
    radius = max(0.3, 0.5 * np.linalg.norm(hi - lo))
    F = np.stack([log["F_x"], log["F_y"], log["F_z"]], axis=1)
    touching = np.linalg.norm(F, axis=1) > 1.0
    push = F[touching].mean(axis=0) if touching.any() else np.array([0.0, 1.0, 0.0])
    az_push = math.degrees(math.atan2(push[1], push[0]))
    fovy = model.vis.global_.fovy
    dist = 0.9 * radius / math.sin(math.radians(fovy) / 2)
    specs = [("main", az_push + 50.0, -25.0)]
    if views == 2:
        specs.append(("plane", az_push, -8.0))
    cams = []
    for name, az, el in specs:
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = center
        cam.distance = dist
        cam.azimuth = az
        cam.elevation = el
        cams.append((name, cam))
    return cams


class SceneDrawer:
    """Adds the overlay geoms to an mjvScene after mjv_updateScene. The trail's segments are
    computed once, when a point is added, and only copied into each frame's scene."""

    def __init__(self, scn, force_scale):
        self.scn = scn
        self.k = force_scale
        self.zero, self.eye = np.zeros(3), np.eye(3).flatten()
        self.rgba = {k: np.array(v, dtype=np.float32) for k, v in COLORS.items()}
        self.trail_points = []
        self.trail_segments = []  # (size, pos, mat) of each mjGEOM_LINE, from mjv_connector
        self._scratch = mujoco.MjvGeom()

    def add_trail_point(self, x):
        """Appends x to the contact path, if it is 2 mm or more from the last point (fewer geoms)."""
        if self.trail_points and np.linalg.norm(x - self.trail_points[-1]) < 2e-3:
            return
        if self.trail_points:
            g = self._scratch
            mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LINE, self.zero, self.zero, self.eye, self.rgba["trail"])
            mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, 3, self.trail_points[-1], x)
            self.trail_segments.append((g.size.copy(), g.pos.copy(), g.mat.flatten().copy()))
        self.trail_points.append(x)

    def trail(self):
        for size, pos, mat in self.trail_segments:
            scn = self.scn
            if scn.ngeom >= scn.maxgeom:
                return
            g = scn.geoms[scn.ngeom]
            mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LINE, size, pos, mat, self.rgba["trail"])
            g.emission = 1.0
            g.category = mujoco.mjtCatBit.mjCAT_DECOR
            scn.ngeom += 1

    def _new(self, rgba, emission=0.0):
        scn = self.scn
        if scn.ngeom >= scn.maxgeom:
            return None
        g = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, self.zero, self.zero, self.eye,
                            np.asarray(rgba, dtype=np.float32))
        g.emission = emission
        g.category = mujoco.mjtCatBit.mjCAT_DECOR
        scn.ngeom += 1
        return g

    def connector(self, kind, width, a, b, rgba, emission=0.0):
        if np.linalg.norm(b - a) < 1e-6 or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            return
        g = self._new(rgba, emission)
        if g is not None:
            mujoco.mjv_connector(g, kind, width, a, b)
            if kind == mujoco.mjtGeom.mjGEOM_ARROW:
                # MuJoCo 4.0.0 draws an arrow half as long as the size[2] = |b - a| that
                # mjv_connector sets (measured here: 0.49 of it at every length); doubled, the
                # tip is at b. tests/video/test_video.py checks the tip and the tail in the pixels.
                g.size[2] *= 2

    def sphere(self, p, r, rgba):
        g = self._new(rgba)
        if g is not None:
            g.size[:] = [r, r, r]
            g.pos[:] = p

    def force(self, p, F, rgba, width):
        """The force on the robot as an arrow whose tip is at the contact point."""
        self.connector(mujoco.mjtGeom.mjGEOM_ARROW, width, p - self.k * F, p, rgba, emission=0.8)


def overlay_text(log, i, summary, con, viewport):
    state = str(log["state"][i])  # plot_run.load_log gives the mode names
    left = "\n".join([summary.get("scenario", ""), "time", "state", "|F_hat| (orange)", "|F| true (magenta)", "F_d"])
    right = "\n".join(["", f"{log['t'][i]:6.2f} s", state, f"{log['Fhat_norm'][i]:5.1f} N",
                       f"{log['F_norm'][i]:5.1f} N", f"{log['F_d'][i]:5.1f} N"])
    mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL, mujoco.mjtGridPos.mjGRID_TOPLEFT, viewport, left, right, con)
    legend = "task frame: u red, v green, w blue\ncontact path: yellow"
    mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL, mujoco.mjtGridPos.mjGRID_BOTTOMLEFT, viewport, legend, "", con)


def gl_camera_json(c):
    """The OpenGL camera mjr_render used (the average of the scene's two eyes, which sit
    ipd/2 to either side), for projecting points into the frames."""
    return {k: (list(map(float, getattr(c, k))) if k in ("pos", "forward", "up") else float(getattr(c, k)))
            for k in ("pos", "forward", "up", "frustum_center", "frustum_width", "frustum_bottom", "frustum_top",
                      "frustum_near", "frustum_far", "orthographic")}


def render(run_dir, to_dir, views=1, fps=30, width=960, height=720, force_scale=0.015, msaa=0):
    run_dir, to_dir = Path(run_dir), Path(to_dir)
    for name, val, lo, hi in (("--views", views, 1, 2), ("--fps", fps, 1, 240), ("--width", width, 64, 3840),
                              ("--height", height, 64, 2160), ("--msaa", msaa, 0, 8)):
        if not lo <= val <= hi:
            fail(f"{name} must be in [{lo}, {hi}] (got {val})")
    if width % 2 or height % 2:
        fail(f"--width and --height must be even for H.264 yuv420p (got {width}x{height})")
    if not (0 < force_scale <= 1):
        fail(f"--force-scale must be in (0, 1] m/N (got {force_scale})")
    if not to_dir.is_dir():
        fail(f"the output folder '{to_dir}' does not exist")
    video, sidecar = to_dir / "run.mp4", to_dir / "video.json"
    for f in (video, sidecar):
        if f.exists() or f.is_symlink():
            fail(f"'{f}' exists; this script never overwrites (use hfvc render RUN_DIR)")
    if shutil.which("ffmpeg") is None:
        fail("ffmpeg not found (scripts/setup.sh installs Debian's ffmpeg)")
    try:
        summary = json.loads((run_dir / "summary.json").read_text())
    except (OSError, ValueError) as e:
        fail(f"cannot read '{run_dir / 'summary.json'}': {e}")
    urdf = summary.get("robot_urdf")
    duration = summary.get("duration_s")
    if not urdf or duration is None:
        fail(f"'{run_dir / 'summary.json'}' has no robot_urdf or duration_s: it was written by an older hfvc; "
             "re-run the scenario")
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not 0 < duration <= 1e6:
        fail(f"'{run_dir / 'summary.json'}': duration_s must be a number in (0, 1e6] s (got {duration!r})")
    if not isinstance(urdf, str) or not Path(urdf).is_file():
        fail(f"the robot's URDF '{urdf}' named in summary.json does not exist")
    try:
        log = load_log(run_dir)
    except (OSError, ValueError, IndexError) as e:
        fail(f"cannot read the log in '{run_dir}' (log.npy or log.csv): {e}")
    missing = [c for c in ("t", "state", "q_true1", "xc_x", "F_x", "Fhat_x", "Fhat_norm", "F_norm", "F_d")
               if c not in log]
    if missing:
        fail(f"the log in '{run_dir}' has no {', '.join(missing)} column(s)")
    if len(log["t"]) < 2:
        fail(f"the log in '{run_dir}' has {len(log['t'])} row(s); a video needs at least 2")
    # load_log maps the state codes to names; keep names
    n = sum(1 for k in log if k.startswith("q_true"))
    t = np.asarray(log["t"], dtype=float)

    t0 = time.perf_counter()
    model = build_model(urdf)
    if model.nq < n:
        fail(f"the URDF '{urdf}' has {model.nq} joints, the log {n}")
    W = width * views
    model.vis.global_.offwidth = W
    model.vis.global_.offheight = height
    model.vis.quality.offsamples = msaa  # 4x multisampling doubles the time per frame on llvmpipe
    data = mujoco.MjData(model)
    times, rows = frame_rows(t, duration, fps)
    cams = cameras(model, data, log, rows, n, views)

    try:
        ctx = mujoco.GLContext(W, height)
        ctx.make_current()
        con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
    except Exception as e:  # noqa: BLE001 - any backend's failure gets the same clear message
        fail(f"cannot create an offscreen OpenGL context with MUJOCO_GL={os.environ['MUJOCO_GL']}: "
             f"{type(e).__name__}: {e}. egl needs Debian's libegl1, libegl-mesa0 and libgl1-mesa-dri "
             "(scripts/setup.sh installs them)")
    mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, con)
    opt = mujoco.MjvOption()
    pert = mujoco.MjvPerturb()
    trail_max = len(rows) + 10
    scn = mujoco.MjvScene(model, maxgeom=model.ngeom + trail_max + 64)
    draw = SceneDrawer(scn, force_scale)
    rgb = np.empty((height, W, 3), dtype=np.uint8)
    full = mujoco.MjrRect(0, 0, W, height)

    tmp = to_dir / ".run.mp4.partial"
    cmd = ["ffmpeg", "-hide_banner", "-loglevel", "error", "-n", "-f", "rawvideo", "-pix_fmt", "rgb24",
           "-s", f"{W}x{height}", "-r", str(fps), "-i", "-", "-c:v", "libx264", "-preset", "veryfast",
           "-crf", "20", "-pix_fmt", "yuv420p", "-movflags", "+faststart", "-f", "mp4", str(tmp)]
    enc = subprocess.Popen(cmd, stdin=subprocess.PIPE)
    gl_meta = []
    is_engaged = np.asarray(log["state"]) == "engaged"  # load_log gives the mode names
    try:
        for k, i in enumerate(rows):
            set_q(model, data, log, i, n)
            xc = vec(log, "xc_", i)
            F = vec(log, "F_", i)
            Fh = vec(log, "Fhat_", i)
            xh = vec(log, "xc_hat_", i) if "xc_hat_x" in log else xc
            if not np.all(np.isfinite(xh)):
                xh = xc
            if is_engaged[i] and np.all(np.isfinite(xc)):
                draw.add_trail_point(xc)
            for v, (name, cam) in enumerate(cams):
                mujoco.mjv_updateScene(model, data, opt, pert, cam, mujoco.mjtCatBit.mjCAT_ALL, scn)
                fn = np.linalg.norm(F)
                if fn > 0.5:  # the hand: a sphere that touches the link at the contact, on the push side
                    draw.sphere(xc - 0.035 * F / fn, 0.035, COLORS["hand"])
                draw.trail()
                if np.linalg.norm(Fh) > 0.5:
                    draw.force(xh, Fh, COLORS["F_hat"], 0.012)
                if fn > 0.5:
                    draw.force(xc, F, COLORS["F_true"], 0.005)
                if is_engaged[i]:
                    for ax in "uvw":
                        d = vec(log, f"{ax}_", i)
                        if np.all(np.isfinite(d)):
                            draw.connector(mujoco.mjtGeom.mjGEOM_ARROW, 0.007, xh, xh + 0.12 * d, COLORS[ax], 0.6)
                vp = mujoco.MjrRect(v * width, 0, width, height)
                mujoco.mjr_render(vp, scn, con)
                if v == 0:
                    overlay_text(log, i, summary, con, vp)
                else:
                    mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL, mujoco.mjtGridPos.mjGRID_TOPLEFT, vp,
                                       "view along the push (motion plane)", "", con)
                if k == 0:  # the cameras are fixed over the run
                    gl_meta.append({"name": name, "viewport_xywh_from_bottom": [v * width, 0, width, height],
                                    "gl_camera": gl_camera_json(mujoco.mjv_averageCamera(scn.camera[0], scn.camera[1]))})
            mujoco.mjr_readPixels(rgb, None, full, con)
            enc.stdin.write(np.ascontiguousarray(rgb[::-1]).tobytes())
        enc.stdin.close()
        if enc.wait() != 0:
            raise BrokenPipeError
    except BaseException as e:
        if enc.poll() is None:
            enc.kill()
        enc.wait()
        tmp.unlink(missing_ok=True)
        if isinstance(e, KeyboardInterrupt):
            sys.exit("render_video: interrupted; no video written")
        if isinstance(e, BrokenPipeError):
            fail(f"ffmpeg stopped (exit code {enc.returncode}); no video written")
        raise
    finally:
        con.free()
        ctx.free()
    os.replace(tmp, video)
    elapsed = time.perf_counter() - t0
    meta = {
        "fps": fps, "frames": len(rows), "duration_s": duration, "width": W, "height": height,
        "force_scale_m_per_N": force_scale, "msaa": msaa, "render_time_s": elapsed, "gl_backend": os.environ["MUJOCO_GL"],
        "colors": COLORS,
        "views": gl_meta,
    }
    sidecar.write_text(json.dumps(meta, indent=2) + "\n")
    return meta


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir")
    p.add_argument("--to", required=True, help="folder to write run.mp4 and video.json into")
    p.add_argument("--views", type=int, default=1, help="1: the main view; 2: and the view along the push")
    p.add_argument("--fps", type=int, default=30)
    p.add_argument("--width", type=int, default=960, help="pixels per view")
    p.add_argument("--height", type=int, default=720)
    p.add_argument("--force-scale", type=float, default=0.015, help="arrow length per newton [m/N]")
    p.add_argument("--msaa", type=int, default=0, help="multisamples per pixel (0: none; 4 is smoother, 2x slower)")
    a = p.parse_args(argv)
    meta = render(a.run_dir, a.to, a.views, a.fps, a.width, a.height, a.force_scale, a.msaa)
    print(f"render_video: {meta['frames']} frames ({meta['width']}x{meta['height']}, {meta['fps']} fps) in "
          f"{meta['render_time_s']:.1f} s")


if __name__ == "__main__":
    main()
