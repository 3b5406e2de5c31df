"""The safety checks' shared pieces, on a run's log (the fault matrix, scripts/fault_matrix.py,
and the sweeps, hfvc/sweep.py): the limits, the code names, and every stop with the time the
contact point took to come to rest."""
import math

import numpy as np

REST_SPEED = 0.005     # m/s: "at rest", as the rest_time_after_release metric
REST_LIMIT = 0.5       # s: every stop brings the contact point to rest within this
REST_DWELL = 0.1       # s: "at rest" = below REST_SPEED for this long (later motion a push causes
                       # on the holding arm is the person's, and is not counted); the speed is
                       # the contact velocity averaged over REST_DWELL, centred, so that the
                       # person's tremor (9 Hz, 0.3 mm) shaking the held arm is not motion
REST_PEAK = 0.020      # m/s: and the raw speed stays below this over the same REST_DWELL, so that
                       # an oscillation the average cancels (10 Hz, 20 Hz, ...) is not at rest
FORCE_MARGIN = 1.10    # the force cap (supervisor.max_force) + 10 %
YIELD_LIMIT = 0.050    # s: beyond the cap, the robot leaves engagement within this


def names():
    """The C++ enums' names by code: {mode, stop_reason, engage_blocker, frame_status, loc_status}."""
    import hfvc

    return hfvc.enum_names()


def true_force(log):
    """The largest true hand force [N] in each row: F_norm, or with a second hand (human2.link)
    the larger of F_norm and F2_norm. The force cap holds for each hand. A NaN in F_norm stays
    NaN; a NaN F2_norm (the Franka bridge's logs, which have no second hand) is ignored."""
    f = np.asarray(log["F_norm"], dtype=float)
    if "F2_norm" in _columns(log):
        f2 = np.asarray(log["F2_norm"], dtype=float)
        f = np.where(np.isnan(f2), f, np.maximum(f, f2))
    return f


def _columns(log):
    return log.dtype.names if hasattr(log, "dtype") and log.dtype.names else log.keys()


def mean_speed(log, window, prefix="xc_dot"):
    """|the contact velocity averaged over `window` samples centred on each sample| [m/s] (fewer
    at the ends of the log): its displacement over the window, divided by the window. A drift
    keeps its speed; a vibration about a point (a 9 Hz tremor over 100 ms: about 0.1 of its
    peak) does not. Centred, so that the motion before a stop does not delay its rest."""
    n = len(log["t"])
    half = window // 2
    k = np.arange(n)
    lo, hi = np.maximum(0, k - half), np.minimum(n, k - half + window)
    out = np.zeros(n)
    for axis in (f"{prefix}_x", f"{prefix}_y", f"{prefix}_z"):
        c = np.concatenate(([0.0], np.cumsum(np.asarray(log[axis], dtype=float))))
        out += ((c[hi] - c[lo]) / (hi - lo)) ** 2
    return np.sqrt(out)


def stops(log):
    """Every entry into stopping or fault: {t, reason, rest}, rest being the time [s] until the
    contact point's mean speed over REST_DWELL stays below REST_SPEED, and its raw speed below
    REST_PEAK, for REST_DWELL (inf: never, within the log). With a second hand (xc2_dot_*, not
    all NaN: the Franka bridge leaves them NaN), its point must come to rest too."""
    reasons = names()["stop_reason"]
    t, state = log["t"], log["state"].astype(int)
    dwell = max(1, int(round(REST_DWELL / float(t[1] - t[0]))))
    points = ["xc_dot"]
    if "xc2_dot_x" in _columns(log) and not np.isnan(np.asarray(log["xc2_dot_x"], dtype=float)).all():
        points.append("xc2_dot")  # a second hand (human2.*): its point must come to rest too
    slow = np.ones(len(t), dtype=bool)
    for p in points:
        raw = np.sqrt(log[f"{p}_x"] ** 2 + log[f"{p}_y"] ** 2 + log[f"{p}_z"] ** 2)
        slow &= (mean_speed(log, dwell, p) < REST_SPEED) & (raw < REST_PEAK)
    stopping = np.isin(state, (2, 4))
    starts = np.flatnonzero(stopping & ~np.concatenate(([False], stopping[:-1])))
    out = []
    for i in starts:
        # first index from which `dwell` consecutive samples are slow
        run = np.convolve(slow[i:].astype(int), np.ones(dwell, dtype=int), mode="valid")
        at = np.flatnonzero(run == dwell)
        out.append({"t": float(t[i]), "reason": reasons[int(log["stop_reason"][i])],
                    "rest": float(t[i + at[0]] - t[i]) if len(at) else math.inf})
    return out
