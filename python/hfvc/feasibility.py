"""Is a drawn task kinematically feasible? For the metrics and the sweeps only: it reads the
ground truth (the simulated hand's link, point and direction) and never reaches the controller.

A task is the contact point p on link k at the initial posture q0, the push direction d (world,
the simulated hand's), and the velocity reference nu_d(t) in the plane of the task frame R_t(d)
from the hand's arrival (t_approach + approach_time) to the end of the task (the first of the
extra push and the release). The point is asked to follow

    p*(t) = p(q0) + integral of R_t[:, :2] nu_d dt.

The task is **feasible** if a joint path q(t) makes p(q(t)) follow p*(t) while every joint stays
`min_joint_margin` inside its position limits and below `max_joint_speed_ratio` of its speed
limit (the supervisor's own stop thresholds), from a posture that may engage
(sigma_min(J_c(q0)) >= `min_engage_sigma`). Near a singularity the joint speed that the path needs
grows as |v| / sigma_min, so the speed bound is also the singularity test.

The search is resolved-rate motion control, q' = J_c^+ (v* + k_p (p* - p)) + (I - J_c^+ J_c) q'_0,
tried with three null-space motions q'_0: none (the minimum-norm joint speed), a pull toward the
middle of the joint ranges, and that pull plus an ascent of the manipulability sqrt(det J_c J_c^T).
The task is feasible if any one of them succeeds. This is a search, not a proof: when all three
fail, the task is reported infeasible with the first reason of the one that went farthest, and a
smarter planner might still find a path (docs/sweeps.md#feasibility).

A diagnostic beside it, `law_inverse_*`: the same path resolved with the hybrid law's own inverse,
J_c^# = M^-1 J_c^T (J_c M^-1 J_c^T)^-1, null space at rest (the nominal model: no mass error, no
payload). It minimises the kinetic energy, so the light wrist joints take most of the motion.
"""
from __future__ import annotations

import math

import numpy as np

STEP = 0.005          # [s] integration step (the point moves <= 0.25 mm per step at 0.05 m/s)
KP = 20.0             # [1/s] position feedback on the path (removes the Euler drift)
MAX_PATH_ERROR = 0.005  # [m] the point farther than this from p*: the path cannot be followed
K_MID = 0.5           # [1/s] null-space pull toward the middle of each joint's range
K_MANIP = 2.0         # null-space manipulability ascent gain [rad/s per unit of d w / d q]
STRATEGIES = ("min_norm", "joint_centre", "joint_centre_manipulability")
LAW = "law_inverse"   # a diagnostic, not a strategy: J_c's inertia-weighted inverse, as the law's


def _kin(hfvc, model, data, link, point, q):
    hfvc.compute_dynamics(model, data, q, np.zeros(model.n))
    hfvc.compute_contact_kinematics(model, data, link, point)
    return np.asarray(data.x_c), np.asarray(data.J_c)


def _margin(q, lo, hi):
    """(the smallest distance of a joint to its limits [rad], that joint's index)."""
    d = np.minimum(q - lo, hi - q)
    j = int(np.argmin(d))
    return float(d[j]), j


def _manipulability(J):
    return math.sqrt(max(np.linalg.det(J @ J.T), 0.0))


def _follow(hfvc, model, data, link, point, q0, path, strategy, margin, speed_cap, lo, hi):
    """Resolved rate along `path` [(t, p*, v*)]; returns (ok, reason, farthest t, worst values)."""
    q = q0.copy()
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    worst = {"min_margin": math.inf, "max_speed_ratio": 0.0, "min_sigma": math.inf}
    for t, p_star, v_star in path:
        p, J = _kin(hfvc, model, data, link, point, q)
        err = np.linalg.norm(p_star - p)
        sigma = np.linalg.svd(J, compute_uv=False)[-1]
        m, j = _margin(q, lo, hi)
        worst["min_margin"] = min(worst["min_margin"], m)
        worst["min_sigma"] = min(worst["min_sigma"], float(sigma))
        if not m >= margin:  # (NaN fails too)
            return False, f"joint {j + 1} within {margin:g} rad of its limit at t = {t:.2f} s", t, worst
        if not err <= MAX_PATH_ERROR:
            return False, f"the point is {1e3 * err:.1f} mm off the path at t = {t:.2f} s", t, worst
        if strategy == LAW:
            Minv = np.linalg.inv(np.asarray(data.M))
            Jp = Minv @ J.T @ np.linalg.pinv(J @ Minv @ J.T)  # (pinv: a singular J gives a speed, not a raise)
        else:
            Jp = np.linalg.pinv(J)
        dq = Jp @ (v_star + KP * (p_star - p))
        if strategy not in ("min_norm", LAW):
            dq0 = K_MID * (mid - q) / half
            if strategy == "joint_centre_manipulability":
                w0, grad, h = _manipulability(J), np.zeros(model.n), 1e-6
                for i in range(model.n):
                    qh = q.copy()
                    qh[i] += h
                    grad[i] = (_manipulability(_kin(hfvc, model, data, link, point, qh)[1]) - w0) / h
                dq0 = dq0 + K_MANIP * grad / max(w0, 1e-6)
            dq = dq + (np.eye(model.n) - Jp @ J) @ dq0
        ratio = float(np.max(np.abs(dq) / speed_cap))
        worst["max_speed_ratio"] = max(worst["max_speed_ratio"], ratio)
        if not ratio <= 1.0:
            j = int(np.argmax(np.abs(dq) / speed_cap))
            return False, (f"joint {j + 1} would need {abs(dq[j]):.2f} rad/s (cap {speed_cap[j]:.2f}) at t = {t:.2f} s, "
                           f"sigma_min {100 * sigma:.1f} cm"), t, worst
        q = q + STEP * dq
    # the last step's end
    m, j = _margin(q, lo, hi)
    worst["min_margin"] = min(worst["min_margin"], m)
    if not m >= margin:
        return False, f"joint {j + 1} within {margin:g} rad of its limit at the end", path[-1][0], worst
    return True, "", path[-1][0] if path else 0.0, worst


def task_feasibility(scenario):
    """{feasible, reason, strategy, min_margin, max_speed_ratio, min_sigma, sigma0, law_inverse_*}
    of the scenario's task (see the module's doc); reason is "" when feasible."""
    import hfvc

    model = scenario.model
    sup = scenario.controller.supervisor
    data = hfvc.RobotData(model)
    link, point = int(scenario.touch_link), np.asarray(scenario.touch_point, dtype=float)
    q0 = np.asarray(scenario.q0, dtype=float)
    lo, hi = np.asarray(model.position_lower), np.asarray(model.position_upper)
    speed_cap = float(sup.max_joint_speed_ratio) * np.asarray(model.velocity_limit)
    p0, J0 = _kin(hfvc, model, data, link, point, q0)
    sigma0 = float(np.linalg.svd(J0, compute_uv=False)[-1])
    out = {"feasible": False, "reason": "", "strategy": "", "sigma0": sigma0, "law_inverse_ok": False,
           "law_inverse_reason": "", "law_inverse_min_margin": None}
    if sigma0 < float(sup.min_engage_sigma):
        out.update(reason=f"sigma_min(J_c(q0)) = {100 * sigma0:.1f} cm < min_engage_sigma "
                          f"{100 * float(sup.min_engage_sigma):.1f} cm: the posture may not engage",
                   min_margin=_margin(q0, lo, hi)[0], max_speed_ratio=0.0, min_sigma=sigma0)
        return out
    ht = scenario.human_times
    t0 = ht["t_approach"] + ht["approach_time"]  # the hand's arrival: a property of the draw alone
    t1 = min(ht["t_extra_push"], ht["t_release"], scenario.duration)
    # the controller's own frame on the push direction (its parameters: the fallback axis too)
    fp = scenario.controller.frame
    status, R = hfvc.TaskFrame(fp).update(np.asarray(scenario.touch_direction) * max(10.0, 2.0 * fp.min_force))
    if status == "no_frame":
        raise ValueError("feasibility: no task frame on the push direction")  # min_force is below the force used
    R = np.asarray(R)
    path, p = [], p0.copy()
    for t in np.arange(t0, t1, STEP):
        nu, _ = scenario.reference_at(float(t), t0)
        v = R[:, :2] @ np.asarray(nu)
        path.append((float(t), p.copy(), v))
        p = p + STEP * v
    # the diagnostic: the path of the law's own inverse, J_c^# = M^-1 J_c^T (J_c M^-1 J_c^T)^-1 with
    # the null space at rest (its kinetic-energy-minimal joint speed: light joints move most)
    ok, reason, _, worst = _follow(hfvc, model, data, link, point, q0, path, LAW, float(sup.min_joint_margin),
                                   speed_cap, lo, hi)
    out.update(law_inverse_ok=ok, law_inverse_reason=reason, law_inverse_min_margin=worst["min_margin"])
    best = None
    for s in STRATEGIES:
        ok, reason, reached, worst = _follow(hfvc, model, data, link, point, q0, path, s, float(sup.min_joint_margin),
                                             speed_cap, lo, hi)
        if ok:
            out.update(feasible=True, strategy=s, **worst)
            return out
        if best is None or reached > best[1]:
            best = (reason, reached, worst)
    out.update(reason=best[0], **best[2])
    return out
