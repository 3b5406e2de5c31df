#!/usr/bin/env python3
"""Figures for one hfvc run, analogous to the paper's Figs. 3-5 and 7-9.

usage: plot_run.py DIR      (reads DIR/log.npy or DIR/log.csv, and DIR/summary.json; writes DIR/*.png)

paper_comparison.png puts the quantities of the paper's Figs. 3-5 (a line, exp. 1) or 7-9 (a
circle, exp. 2) on one page, in the paper's layout, axes and units, to hold next to the paper:
residual, |F_hat| and the velocity error over time; the contact path in the Cartesian plane
orthogonal to the main push axis (XZ for exp. 1, YZ for exp. 2) and in XY; the path in 3-D.
"""
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


# hfvc::Mode codes, as stored in log.npy's `state` field
MODES = ["idle", "engaged", "stopping", "hold", "fault"]


def load_log(out):
    """The run's log as {column: array}; `state` as mode names. Prefers log.npy."""
    if (out / "log.npy").exists():
        rec = np.load(out / "log.npy")
        log = {name: rec[name] for name in rec.dtype.names}
        log["state"] = np.array(MODES)[log["state"].astype(int)]
        return log
    return load_csv(out / "log.csv")


def load_csv(path):
    with open(path) as f:
        header = f.readline().strip().split(",")
    state_col = header.index("state")
    cols = [i for i in range(len(header)) if i != state_col]
    data = np.genfromtxt(path, delimiter=",", skip_header=1, usecols=cols)
    log = {header[i]: data[:, k] for k, i in enumerate(cols)}
    log["state"] = np.genfromtxt(path, delimiter=",", skip_header=1, usecols=[state_col], dtype=str)
    return log


def main(out):
    out = Path(out)
    log = load_log(out)
    summary = json.loads((out / "summary.json").read_text())
    name = summary["scenario"]
    ev = summary["events"]
    t = log["t"]
    engaged = log["state"] == "engaged"
    n = sum(1 for k in log if k.startswith("r") and k[1:].isdigit())

    def mark(ax):
        for key, style in (("t_engage", "g--"), ("t_extra_push", "m:"), ("t_release", "k:")):
            if ev.get(key) is not None:
                ax.axvline(ev[key], color=style[0], linestyle=style[1:], linewidth=0.8)

    # Fig. 3/7 analogue: residual, |F_hat| with |F| and F_d, velocity error
    fig, axs = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    for i in range(1, n + 1):
        axs[0].plot(t, log[f"r{i}"], label=f"r{i}", linewidth=0.8)
    axs[0].set_ylabel("residual r [N m]")
    axs[0].legend(ncol=4, fontsize=7)
    axs[1].plot(t, log["Fhat_norm"], label="|F_hat| (estimated)", linewidth=0.8)
    axs[1].plot(t, log["F_norm"], label="|F| (true)", linewidth=0.8)
    axs[1].plot(t, log["F_d"], "k--", label="F_d", linewidth=0.8)
    axs[1].set_ylabel("contact force [N]")
    axs[1].legend(fontsize=7)
    e_u = np.where(engaged, log["nud_u"] - log["nu_true_u"], np.nan)
    e_v = np.where(engaged, log["nud_v"] - log["nu_true_v"], np.nan)
    axs[2].plot(t, 1e3 * e_u, label="e_u", linewidth=0.8)
    axs[2].plot(t, 1e3 * e_v, label="e_v", linewidth=0.8)
    axs[2].set_ylabel("velocity error nu_d - nu [mm/s]")
    axs[2].set_xlabel("time [s]")
    axs[2].legend(fontsize=7)
    for ax in axs:
        mark(ax)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{name}: residual, force, velocity error")
    fig.tight_layout()
    fig.savefig(out / "residual_force_velocity.png", dpi=110)
    plt.close(fig)

    # Fig. 4/8 analogue: path in the motion plane and top view; Fig. 5/9: 3-D
    x, y, z = log["xc_x"], log["xc_y"], log["xc_z"]
    sel = engaged
    if sel.sum() > 1:
        u = np.array([np.nanmean(log[f"u_{c}"][sel]) for c in "xyz"])
        u /= np.linalg.norm(u)
        v = np.array([np.nanmean(log[f"v_{c}"][sel]) for c in "xyz"])
        v -= v.dot(u) * u
        v /= np.linalg.norm(v)
        P = np.stack([x, y, z], axis=1)
        pu, pv = P @ u, P @ v
        fig, axs = plt.subplots(1, 2, figsize=(11, 5))
        axs[0].plot(pu[sel] - pu[sel][0], pv[sel] - pv[sel][0], linewidth=0.8)
        axs[0].set_xlabel("u (motion plane) [m]")
        axs[0].set_ylabel("v (motion plane) [m]")
        axs[0].set_title("contact path in the motion plane (engaged)")
        axs[0].axis("equal")
        axs[1].plot(x[sel], y[sel], linewidth=0.8)
        axs[1].set_xlabel("x [m]")
        axs[1].set_ylabel("y [m]")
        axs[1].set_title("top view (XY)")
        axs[1].axis("equal")
        for ax in axs:
            ax.grid(alpha=0.3)
        fig.suptitle(name)
        fig.tight_layout()
        fig.savefig(out / "path_plane_and_top.png", dpi=110)
        plt.close(fig)

    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(x[sel], y[sel], z[sel], linewidth=0.8)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(f"{name}: contact point in 3-D (engaged)")
    fig.tight_layout()
    fig.savefig(out / "path_3d.png", dpi=110)
    plt.close(fig)
    paper_comparison(out, log, summary)


def paper_comparison(out, log, summary):
    """One page with the paper's Figs. 3-5 or 7-9, in their layout: left, the three time plots of
    Fig. 3/7 (top to bottom); right, Fig. 4/8 (a) and (b), then Fig. 5/9."""
    t = log["t"]
    engaged = log["state"] == "engaged"
    n = sum(1 for k in log if k.startswith("r") and k[1:].isdigit())
    circle = summary["metrics"].get("circle_radius", {}).get("value") is not None
    figs = (7, 8, 9) if circle else (3, 4, 5)
    # the paper names the motion plane by the Cartesian axes orthogonal to the main push
    if engaged.any():
        push = np.array([np.nanmean(log[f"Fhat_{c}"][engaged]) for c in "xyz"])
    else:
        push = np.array([0.0, 1.0, 0.0])
    axis = int(np.argmax(np.abs(push)))
    plane = [a for a in range(3) if a != axis]
    names = "XYZ"
    P = np.stack([log["xc_x"], log["xc_y"], log["xc_z"]], axis=1)
    fig = plt.figure(figsize=(14, 9))
    gs = fig.add_gridspec(3, 2, width_ratios=[1.3, 1.0])
    ax_r = fig.add_subplot(gs[0, 0])
    ax_f = fig.add_subplot(gs[1, 0], sharex=ax_r)
    ax_e = fig.add_subplot(gs[2, 0], sharex=ax_r)
    for i in range(1, n + 1):
        ax_r.plot(t, log[f"r{i}"], label=f"r{i}", linewidth=0.8)
    ax_r.set_ylabel("r [Nm]")
    ax_r.legend(ncol=n, fontsize=7, loc="upper right")
    ax_r.set_title(f"Fig. {figs[0]} [top]: residual vector components", fontsize=9)
    ax_f.plot(t, log["Fhat_norm"], label="||F_hat|| (estimated)", linewidth=0.9)
    ax_f.plot(t, log["F_norm"], label="||F|| (true, not in the paper)", linewidth=0.7, alpha=0.7)
    ax_f.set_ylabel("||F_hat|| [N]")
    ax_f.legend(fontsize=7, loc="upper right")
    ax_f.set_title(f"Fig. {figs[0]} [center]: norm of the estimated contact force", fontsize=9)
    e_u = np.where(engaged, log["nud_u"] - log["nu_true_u"], np.nan)
    e_v = np.where(engaged, log["nud_v"] - log["nu_true_v"], np.nan)
    ax_e.plot(t, e_u, label="e_nu,u", linewidth=0.8)
    ax_e.plot(t, e_v, label="e_nu,v", linewidth=0.8)
    ax_e.set_ylabel("velocity error [m/s]")
    ax_e.set_xlabel("time [s]")
    ax_e.legend(fontsize=7, loc="upper right")
    ax_e.set_title(f"Fig. {figs[0]} [bottom]: velocity error nu_d - nu (engaged)", fontsize=9)
    for ax in (ax_r, ax_f, ax_e):
        ax.grid(alpha=0.3)
    right = gs[:, 1].subgridspec(3, 2, height_ratios=[1, 0.05, 1.3], wspace=0.45)
    ax_a = fig.add_subplot(right[0, 0])
    ax_b = fig.add_subplot(right[0, 1])
    ax_3 = fig.add_subplot(right[2, :], projection="3d")
    sel = engaged
    Pe = np.where(sel[:, None], P, np.nan)  # NaN outside engagement: separate stretches stay apart
    ax_a.plot(Pe[:, plane[0]], Pe[:, plane[1]], linewidth=0.8)
    ax_a.set_xlabel(f"{names[plane[0]]} [m]")
    ax_a.set_ylabel(f"{names[plane[1]]} [m]")
    ax_a.set_title(f"Fig. {figs[1]} [left]: x_c in the {names[plane[0]]}{names[plane[1]]} plane", fontsize=9)
    ax_b.plot(Pe[:, 0], Pe[:, 1], linewidth=0.8)
    ax_b.set_xlabel("X [m]")
    ax_b.set_ylabel("Y [m]")
    ax_b.set_title(f"Fig. {figs[1]} [right]: x_c in the XY plane (top)", fontsize=9)
    for ax in (ax_a, ax_b):
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    ax_3.plot(Pe[:, 0], Pe[:, 1], Pe[:, 2], linewidth=0.8)
    if sel.any():  # equal scales on the three axes, so that a circle looks like one
        lo, hi = np.nanmin(Pe, axis=0), np.nanmax(Pe, axis=0)
        mid, half = 0.5 * (lo + hi), 0.5 * max(float(np.max(hi - lo)), 1e-3)
        ax_3.set_xlim(mid[0] - half, mid[0] + half)
        ax_3.set_ylim(mid[1] - half, mid[1] + half)
        ax_3.set_zlim(mid[2] - half, mid[2] + half)
        ax_3.set_box_aspect((1, 1, 1))
    ax_3.set_xlabel("X [m]")
    ax_3.set_ylabel("Y [m]")
    ax_3.set_zlabel("Z [m]")
    ax_3.tick_params(labelsize=7)
    ax_3.set_title(f"Fig. {figs[2]}: x_c in 3-D (engaged)", fontsize=9)
    fig.suptitle(f"{summary['scenario']}: the quantities of the paper's Figs. {figs[0]}-{figs[2]} "
                 f"(main push along {names[axis]})")
    fig.tight_layout()
    fig.savefig(out / "paper_comparison.png", dpi=100)
    plt.close(fig)
    return figs, names[plane[0]] + names[plane[1]]


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
