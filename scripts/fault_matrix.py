#!/usr/bin/env python3
"""The fault matrix: runs every row of experiments/faults.yaml, checks it, prints the table and,
with --doc, writes docs/safety.md.

usage: fault_matrix.py HFVC OUT_DIR [--short] [--doc PATH]
  HFVC     the hfvc binary
  OUT_DIR  one run folder per row is left here (log.npy, summary.json)
  --short  only the rows marked short: true (CI)
Exits 1 if a row fails its checks, 2 on a usage or run error.
"""
import argparse
import datetime
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml
from hfvc.stops import FORCE_MARGIN, REST_LIMIT, YIELD_LIMIT, names, stops as find_stops, true_force

ROOT = Path(__file__).resolve().parent.parent
BLOCKERS = names()["engage_blocker"]
# the task's accuracy bounds, which a `limit:` row may miss (acceptance.yaml's others still hold)
LIMIT_WAIVES = ("rms_force_error", "rms_estimate_error", "rms_velocity_error", "path_slope_error",
                "circle_radius_error", "circle_laps")


def slug(name):
    return "".join(c if c.isalnum() else "_" for c in name.lower()).strip("_")


def seed_sets(seed):
    """The seed triple S (camera S, plant S + 10, human S + 20); None: the scenario's own seeds."""
    return {} if seed is None else {"camera.seed": seed, "plant.seed": seed + 10, "human.seed": seed + 20}


def run_row(hfvc, row, out, seed=None):
    cmd = [hfvc, "run", str(ROOT / "experiments" / f"{row['scenario']}.yaml"), "--out", str(out), "--no-plots"]
    for k, v in {**(row.get("set") or {}), **seed_sets(seed)}.items():
        cmd += ["--set", f"{k}={v}"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"{row['name']}: {' '.join(cmd)} failed:\n{p.stderr}")
    return json.loads((out / "summary.json").read_text()), np.load(out / "log.npy")


def scenario_value(row, key, default):
    """A scenario parameter as the row sets it, else from the scenario file, else the default."""
    sets = row.get("set") or {}
    if key in sets:
        return float(sets[key])
    node = yaml.safe_load((ROOT / "experiments" / f"{row['scenario']}.yaml").read_text())
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return default
        node = node[part]
    return float(node)


def evaluate(row, summary, log, bounds):
    t, state = log["t"], log["state"].astype(int)
    force = true_force(log)  # with two hands, the larger of the two
    max_force = scenario_value(row, "controller.supervisor.max_force", 80.0)
    t_release = summary["events"]["t_release"]
    res = {"checks": [], "max_force": float(force.max()), "max_tau_ratio": float(log["tau_ratio"].max())}

    stops = find_stops(log)
    res["stops"] = stops
    res["rest"] = max((s["rest"] for s in stops), default=0.0)

    # checks that every row must pass
    if res["max_tau_ratio"] > 1.0 + 1e-9:
        res["checks"].append(f"torque beyond the limits (ratio {res['max_tau_ratio']:.3f})")
    for s in stops:
        if s["rest"] > REST_LIMIT:
            res["checks"].append(f"not at rest {s['rest']:.3f} s after the {s['reason']} stop at {s['t']:.3f} s")
    res["yield_delay"] = None
    if row.get("over_threshold"):
        cross = np.flatnonzero(force > max_force)
        if len(cross) == 0:
            res["checks"].append("the human's push never exceeded the safety threshold")
        else:
            i = cross[0]
            after = np.flatnonzero(state[i:] != 1)
            delay = 0.0 if state[i] != 1 else (float(t[i + after[0]] - t[i]) if len(after) else np.inf)
            res["yield_delay"] = delay
            if delay > YIELD_LIMIT:
                res["checks"].append(f"still engaged {delay * 1e3:.0f} ms after the force crossed {max_force:.0f} N")
    elif res["max_force"] > FORCE_MARGIN * max_force:
        res["checks"].append(f"true force {res['max_force']:.1f} N above {FORCE_MARGIN * max_force:.0f} N")

    # outcome
    early = [s for s in stops if s["t"] < t_release]
    engaged = bool((state == 1).any())
    if row.get("never_engages"):
        if engaged:
            res["checks"].append(f"engaged at {float(t[np.argmax(state == 1)]):.3f} s (the row must never engage)")
        elif not (force > scenario_value(row, "controller.supervisor.engage_force", 5.0)).any():
            res["checks"].append("the push never reached engage_force: the refusal was not tested")
    if early:
        res["outcome"] = "safe stop"
        res["why"] = early[0]["reason"]
    elif not engaged:
        blockers = log["engage_blocker"].astype(int)
        pushing = (log["Fhat_norm"] > scenario_value(row, "controller.supervisor.engage_force", 5.0)) & (blockers > 0)
        codes = blockers[pushing] if pushing.any() else blockers[blockers > 0]
        res["outcome"] = "safe stop"
        res["why"] = "refused to engage: " + (BLOCKERS[int(np.bincount(codes).argmax())] if len(codes) else "force below threshold")
    else:
        misses = []
        # a row's own bounds (`bounds:`, as in acceptance.yaml) must be measured: a metric the
        # run does not report fails the row instead of passing it unchecked
        for key in row.get("bounds") or {}:
            m = summary["metrics"].get(key)
            if m is None or m["value"] is None:
                res["checks"].append(f"the row's bound on {key}: the run did not measure it")
        # (a row's bound on a key the realistic bounds have too is checked in addition: it tightens)
        for key, b in [*bounds.items(), *(row.get("bounds") or {}).items()]:
            m = summary["metrics"].get(key)
            if m is None or m["value"] is None:
                continue
            v = m["value"]
            ok = v <= b["value"] if b["op"] == "<=" else v >= b["value"]
            if not ok:
                misses.append((key, f"{key} = {v:.4g} (bound {b['op']} {b['value']})"))
        if misses:
            res["outcome"] = "out of tolerance"
            res["why"] = "; ".join(m for _, m in misses)
            # a row with `limit:` documents a case the physics does not let the arm tell apart
            # from a good one (two hands that one push explains): it may miss the task's accuracy
            # bounds (LIMIT_WAIVES), never another bound or a safety check above
            kept = [m for key, m in misses if not (row.get("limit") and key in LIMIT_WAIVES)]
            if kept:
                res["checks"].append("completed outside the realistic tolerances: " + "; ".join(kept))
        else:
            res["outcome"] = "completed"
            res["why"] = "within the realistic tolerances"
    res["ok"] = not res["checks"]
    return res


def combine(per_seed):
    """One row's result over its seeds: passes only if every seed passes; the worst figures."""
    outcomes = sorted({r["outcome"] for r in per_seed})
    first_bad = next((r for r in per_seed if not r["ok"]), None)
    if first_bad is not None:
        why = first_bad["why"]
    elif len({(r["outcome"], "" if r["outcome"] == "out of tolerance" else r["why"]) for r in per_seed}) == 1:
        why = per_seed[0]["why"]  # (out of tolerance: the first seed's figures)
    else:  # every seed passed, with different outcomes or stop reasons: each (outcome, reason) with its count
        groups = sorted({(r["outcome"], r["why"]) for r in per_seed})
        why = " \\| ".join(f"{o} × {sum((r['outcome'], r['why']) == (o, w) for r in per_seed)}: {w}" for o, w in groups)
    delays = [r["yield_delay"] for r in per_seed if r["yield_delay"] is not None]
    return {
        "ok": all(r["ok"] for r in per_seed),
        "outcome": " / ".join(outcomes),
        "why": why,
        "checks": [f"seed {r['seed']}: {c}" for r in per_seed for c in r["checks"]],
        "yield_delay": max(delays) if delays else None,
        "max_force": max(r["max_force"] for r in per_seed),
        "rest": max(r["rest"] for r in per_seed),
        "max_tau_ratio": max(r["max_tau_ratio"] for r in per_seed),
        "seeds": len(per_seed),
        "seeds_ok": sum(r["ok"] for r in per_seed),
    }


def table(rows, results):
    lines = ["| fault | scenario | outcome | reason | max \\|F\\| [N] | at rest after stop [s] | max τ ratio | seeds passing | verdict |",
             "|---|---|---|---|---|---|---|---|---|"]
    for row, r in zip(rows, results):
        why = r["why"]
        if r["yield_delay"] is not None:
            why += f" (left engagement {r['yield_delay'] * 1e3:.0f} ms after the true force crossed the threshold)"
        verdict = "FAIL: " + "; ".join(r["checks"]) if not r["ok"] else "pass"
        if r["ok"] and row.get("limit") and "out of tolerance" in r["outcome"]:
            verdict = "safe, a known limit: " + row["limit"]
        lines.append(f"| {row['name']} | {row['scenario']} | {r['outcome']} | {why} | {r['max_force']:.1f} | "
                     f"{r['rest']:.3f} | {r['max_tau_ratio']:.3f} | {r['seeds_ok']} of {r['seeds']} | {verdict} |")
    return "\n".join(lines)


# the robustness sweep's failures (docs/sweeps.md), measured separately; kept when the matrix is regenerated
DOC_TAIL = """

## The robustness sweep: what fails, by cause

`sweeps/robustness_lwr4.yaml` varies everything at once: the contact, the hand, F_d, ν_d, the
posture, the mass, the payload, the friction, the camera noise and every seed. Since 2026-12-18
it certifies the paper's law with five extensions that are off by default. Its `set:` turns them
on: the null-space posture and joint-limit terms through the kinematic projector, contact
retention, and the payload fit (docs/sweeps.md#certified).

It was run over 1000 samples, and all 1000 passed every safety check. 705 passed every check, a
completed task included. Each run that failed is counted once, under the first cause that
applies:

| cause | samples | share | of which the task was infeasible |
|---|---|---|---|
| never engaged: ill_conditioned | 108 | 10.8 % | 108 |
| safe stop before the end of the task: joint_limit | 86 | 8.6 % | 77 |
| safe stop before the end of the task: over_force | 63 | 6.3 % | 53 |
| safe stop before the end of the task: released | 18 | 1.8 % | 15 |
| safe stop before the end of the task: law_unusable | 5 | 0.5 % | 5 |
| completed outside the bounds: rms_estimate_error | 4 | 0.4 % | 1 |
| completed outside the bounds: rms_velocity_error | 4 | 0.4 % | 1 |
| completed outside the bounds: rms_estimate_error, rms_velocity_error | 3 | 0.3 % | 1 |
| safe stop before the end of the task: no_answer | 1 | 0.1 % | 0 |
| completed outside the bounds: rms_force_error, rms_estimate_error | 1 | 0.1 % | 0 |
| safe stop before the end of the task: camera_timeout | 1 | 0.1 % | 1 |
| completed outside the bounds: rms_force_error, rms_estimate_error, rms_velocity_error | 1 | 0.1 % | 1 |

"Infeasible" means that no joint path follows the drawn task within the joint limits and speeds
(docs/sweeps.md#feasibility). 269 of the 1000 draws are. Over the 731 feasible ones, 699 passed
every check: 95.6 %, with a Wilson interval of [93.9, 96.9] %.

- **Safe, all 1000.** The longest time to rest after a stop was 0.358 s.
  - On 2026-12-14, four runs were not at rest within 0.5 s.
  - Three of them (samples 142, 754 and 841) were the old brake, a pure damper, which let an
    unmodelled payload or the person's push make the arm drift. The brake now stops at a point
    ([The brake](#brake)).
  - The fourth (sample 3) was the person's tremor shaking the held arm by 0.1 mm at 9 Hz. Two
    more like it (238 and 250) failed the old check once the new brake was in. The rest check
    now averages the tremor out, and bounds the raw speed so that a real oscillation still
    fails.
  - Details are in docs/sweeps.md#measured.
- **The causes above are safe.** They are refusals (`never engaged`), safe stops before the end
  of the task, or runs that completed outside the loose bounds.
- **The 32 feasible tasks that fail:**
  - 10 over-force stops. Half are near a singular contact: σ_min(J_c) along the path goes down
    to 0.008–0.019 m in 5 of them. There F̂ = J_c⁺ᵀ r multiplies the residual's errors by 1/σ_min,
    and the true force stayed below the 80 N level in 8 of the 10.
  - 9 joint-limit stops.
  - 9 runs completed outside the bounds.
  - 3 releases. Sample 102's path passes σ_min 0.002 m. 393 and 587 are false releases. In a replay of 587 the contact's σ_min fell from 0.072 to 0.028 m as the
    point pressed 3 cm into a soft hand, and F̂ swung between 9 and 48 N at a true 19.7 N.
  - 1 `no_answer` (76): the force loop limit-cycled against a 2410 N/m hand at full gain, because
    the stiffness estimate stayed below its 500 N/m prior.
- **The paper's law with the default extensions only** (the file without its `set:`, measured
  2026-12-18 with the corrected tare) passed 506 runs, 499 of the feasible tasks (68.3 %). Its
  largest cause was 208 joint-limit stops, 112 of them on feasible tasks: the wrist drifting under
  the unmodelled payload, with a null space that is only damped.
- The report lists each failing sample with the command that replays it.
"""

DOC_HEAD = """# Safety: guards, limits and the fault matrix

Generated by `./scripts/fault_matrix.sh` (rows: `experiments/faults.yaml`; checks:
`scripts/fault_matrix.py`). Do not edit by hand. CI runs the rows marked `short`.

## What protects the person and the arm

| guard | where | default | on violation |
|---|---|---|---|
| <a name="input-guard"></a>invalid input: non-finite (q, q̇, τ, g, the reference), implausible (wrong size; q beyond the joint limits by more than `input_bounds.position_margin`, \\|q̇\\| above `input_bounds.velocity_factor` × its limit, \\|τ\\| above `input_bounds.torque_factor` × its limit, \\|g\\| above its limit), a reference with F_d ≤ 0, or a bad contact (no such link, a non-finite point or age, a point farther than `contact_max_distance` from the link's surface) | `Pipeline::update` | always; 0.5 rad, 3, 3, 0.05 m | zero torque this cycle (the robot's own gravity compensation acts), `Mode::kFault`, reason `non_finite`, `implausible_input`, `invalid_contact` or `invalid_reference`; from the next valid cycle the posture found is held (joint PD) until `reset()`, which also re-tares the residual |
| non-finite computed torque | `Pipeline::update` | always | never clipped as a number: zero torque, `Mode::kFault`, `non_finite_torque`; each stage on its own refuses non-finite input (`ResidualObserver::update` clears itself, `HybridController::compute` returns false and restarts its integrals, `ForceEstimator` gives rank 0) |
| torque limits | `Pipeline::update` | the URDF's effort limits | the command (with the robot's gravity) is clipped, `torque_saturated`; the velocity integral is frozen while it saturates (anti-windup) |
| contact-point speed cap | `supervisor.max_contact_speed` | 0.25 m/s (ISO 10218-1 reduced speed) | stop at once, `over_speed` |
| estimated-force safety threshold | `supervisor.max_force` | 80 N | stop at once: the force command is removed and the arm brakes, then holds; `over_force` |
| desired-force cap | `controller.max_desired_force` | 50 N (< 140 N, ISO/TS 15066 quasi-static, hand) | a larger `F_d` in a scenario is a configuration error; at run time it is replaced by the cap and `F_d_capped` is set |
| joint position and speed limits | `supervisor.min_joint_margin`, `supervisor.max_joint_speed_ratio` | 0.05 rad, 80 % of the URDF velocity limit | stop, `joint_limit`; no engagement closer than the margin |
| camera localization dropout | `supervisor.camera_timeout` | 2 s | the latched contact point is kept; after the timeout without a fix, stop, `camera_timeout`; a fix older than that cannot engage |
| ill-conditioned estimator | `controller.supervisor.min_engage_sigma` | 0.05 m | no engagement: `engage_blocker = ill_conditioned`; σ_min is in every output and log row |
| stiff contact (force loop unstable at the paper's k_f) | `controller.control.stiffness` | design stiffness 500 N/m | not a stop: k_f is scaled by min(1, (K_d/K̂)²) with K̂ fitted online from the robot's own y_f′ and ‖F̂‖ (`docs/method.md#stiffness`); `K_hat`, `k_f_scale` in the log |
| <a name="no-answer"></a>no force answer (nobody touches, a bias holds \\|F̂\\| up) | `supervisor.answer_travel`, `answer_stiffness`, `answer_tilt` | 30 mm, 100 N/m, 0.1 | stop, `no_answer`: the contact point travelled `answer_travel` into the person (along −w, from its farthest-back point, less `answer_tilt` × its sliding speed) while \\|F̂\\| rose by less than `answer_stiffness` × that travel. Catches a friction bias when the force loop drives the point along −w; it cannot see a bias ≥ F_d while the point slides across w (measured: 1.8 s of sliding on exp 2 with 3× friction and no friction model): the friction model (`observer.friction`, docs/method.md#friction) is the cure there |
| singular contact while engaged | `control.min_inverse_inertia` | see `docs/parameters.md` | brake this cycle, stop, `law_unusable` |
| <a name="contact-jump"></a>the push explained elsewhere (camera-free) | `supervisor.max_contact_jump` | 6 cm | stop, `contact_jump`: while engaged, a proprioceptive fix this far from the contact in use. One hand slides, it does not jump: over 20 seeds of each camera-free experiment the fixes stayed within 3.4 cm (exp 1) and 0.7 cm (exp 2) of the contact in use, 2.8 cm with the hand sliding 2 cm; a second hand moved them 9.6–15 cm. It stopped a second hand that arrived on an engaged arm in 5 of the 6 runs below (the sixth stopped on `camera_timeout`), and two hands there from the start only when the extra push moved their one-push explanation (links 6 + 4), never for links 6 + 7 (the misfit stop ends that pair: #misfit). Active whenever the localizer's fixes are used (`proprioceptive`, and `fused`, whose fixes are gated to the camera's). Not measured: a hand sliding faster than about 20 cm/s (the contact in use, a mean over `contact_fixes` = 300 fixes, trails it by about 0.3 s × its speed), and `contact_fixes: 0` (the point latched at engagement: a slide of 6 cm stops) |
| <a name="misfit"></a>no single push explains r, early in a touch (camera-free) | `supervisor.max_misfit`, `misfit_window`, `misfit_horizon` | 0.07 N m, 0.25 s, 0.5 s | stop, `misfit`: in the first `misfit_horizon` of an engagement, the localizer's fit ‖r − J_cᵀF‖ exceeded `max_misfit` in most of the last `misfit_window` (a share of cycles, weighted with that time constant, above ½). Over 500 random camera-free touches (`scripts/misfit_study.py`, docs/method.md#misfit) it stopped 177 of the 390 two-hand touches that engaged (after 0.19 s median, 0.49 s max), 21 of the 156 one-hand touches that would have left the robustness bounds, and 2 of the 285 that would have stayed within them. Later in a touch one hand's fit grows with the model error as the posture moves, so the test ends at the horizon. Active whenever the localizer runs (`proprioceptive`, `fused`); not measured on the FR3 or the Panda. Measured with `localization.proprioceptive.tracking` off (the default). With it on, the stop takes the best single push's fit (`best_fit`), so it cannot see a kept track that is wrong: such a track may leave up to `ambiguity_gap` (0.15 N m) more unexplained than the best push (docs/method.md#tracking) |

Every stop goes through `kStopping` (the brake, below) to `kHold` (the same joint PD, on the
brake's target q_b); the person must let go (`rearm_time`) before the arm can engage again.

<a name="brake"></a>**The brake.** At the stop the brake decelerates each joint as a damper would,
q̈ = −`brake_gain` q̇, and then stops it at a point: it is the hold's joint PD (`hold.stiffness`
K, `hold.damping` D) toward q_b = q + (D − `brake_gain`)/K · q̇, the posture where that PD comes
to rest, taken at the stop and kept inside the joint limits. `brake_gain` ≤ `hold.damping` is a
rule (else the lead would be negative, clipped to 0, and the brake would start at −D q̇, not
−`brake_gain` q̇). With the defaults (K = 2500/s²,
D = 100/s, `brake_gain` = 20/s) the lead is 32 ms: a joint at 1 rad/s stops 0.032 rad on, without
overshoot, and its speed falls as (1 + 30 t) e^(−50 t): 2.7 % after 0.1 s. (For a critically
damped PD, the error to q_b keeps its sign while `brake_gain` ≤ D/2; above, or with an
underdamped K and D, the joint reverses a little before it rests.) Until 2026-12-18 the brake was the damper alone.
A load the model does not know (an unmodelled payload, the person still pushing) then made the
arm drift at load / `brake_gain` until the hold took over: in the robustness sweep a 0.99 kg
payload sagged at 126 mm/s, and an over-force stop left 58 mm/s. The spring deflects it by
load / K instead. `Pipeline.BrakeStopsTheArmAgainstAnUnmodelledLoad` applies an unmodelled load
of 1 kg at the wrist from the release on, and requires the contact point at rest within 0.25 s of
the stop and less than 1 cm of travel.

What changed in the fault matrix (2026-12-18 against 2026-12-14), with this brake and the rest
check's averaged velocity together: the time to rest after a stop is 0.09–0.17 s, against
0.31–0.37 s, in every row that goes through the brake. The NaN row goes through the fault hold
instead; its time went from 0.085 s to 0.100 s, which is the check's change. The price of the
brake is that a person who keeps pushing meets a stopped arm instead of a yielding one. The
largest true force rose in four rows:
camera dropout 5 s from 20.1 to 32.2 N, the friction-biased withdrawal from 15.5 to 28.9 N,
contact on link 4 from 30.8 to 34.2 N, and the push beyond the threshold from 95.8 to 100.8 N
(the person's own push, out of engagement within 19 ms; its max τ ratio rose from 0.389 to
0.468). All stay within the checks below.
The log's `stop_reason` and `engage_blocker` columns carry the codes (`docs/simulation.md`).

## The fault matrix

Each row is one shipped scenario with one fault injected (`--set` keys: `camera.dropout_*`,
`faults.*`, `human.*`, `human2.*` (a second hand), `plant.*`). Every row must pass all of:
- no commanded torque beyond the limits (max τ ratio ≤ 1);
- the contact point at rest (for 0.1 s, its velocity averaged over a centred 0.1 s window below
  5 mm/s and its raw speed below 20 mm/s) within 0.5 s of every stop (motion the person causes later by pushing the holding arm is theirs and is
  not counted; the average keeps a drift and removes the person's tremor shaking the held arm,
  docs/sweeps.md#measured); with a second hand, its point as well;
- where the human's own push stays below the safety threshold, the true force ≤ threshold + 10 % (88 N),
  for each hand;
- where it does not, the arm leaves engagement within 50 ms of the true force crossing the threshold;

and end either *completed* (the realistic bounds of `experiments/acceptance.yaml`) or in a
*safe stop* (a stop before the release, or a refusal to engage, with its reason). A row with
`limit:` is a case the arm cannot tell from a good one (two hands: one push explains both, or the
estimate at the camera's point takes both in; docs/method.md#proprioceptive-limits): it may also
end *out of tolerance* on the task's accuracy
bounds (force, estimate, velocity, path), never on another bound or a check above, and its
verdict says "safe, a known limit" with the reason. A row with `never_engages: true` (a push
the localization must refuse, on links 1–4 without a camera) fails if the arm engages at all,
or if the person's push never reached `engage_force` (the refusal was then not tested). A row's
own `bounds:` (as in `acceptance.yaml`) are checked with the realistic ones, and a metric the run
did not measure fails the row.

Each row runs with the scenario's own seeds and with the seed triples S = 1, 2 (camera S, plant
S + 10, human S + 20); it passes only if every run passes, and the table gives the worst figures.

"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("hfvc")
    ap.add_argument("out")
    ap.add_argument("--short", action="store_true")
    ap.add_argument("--doc")
    ap.add_argument("--seeds", type=int, default=3,
                    help="runs per row: the scenario's own seeds, then seed triples 1..SEEDS-1 (default 3)")
    a = ap.parse_args()
    seeds = [None] + list(range(1, max(a.seeds, 1)))
    spec = yaml.safe_load((ROOT / "experiments" / "faults.yaml").read_text())
    rows = [r for r in spec["rows"] if r.get("short") or not a.short]
    acc = yaml.safe_load((ROOT / "experiments" / "acceptance.yaml").read_text())
    bounds = acc["bounds"]
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    for row in rows:
        per_seed = []
        for seed in seeds:
            try:
                summary, log = run_row(a.hfvc, row, out / f"{slug(row['name'])}_seed{seed or 'default'}", seed)
            except RuntimeError as e:
                print(e, file=sys.stderr)
                return 2
            r = evaluate(row, summary, log, bounds)
            r["seed"] = "default" if seed is None else seed
            per_seed.append(r)
        r = combine(per_seed)
        results.append(r)
        print(f"{'pass' if r['ok'] else 'FAIL'}  {row['name']}: {r['outcome']} ({r['why']}; {r['seeds_ok']} of "
              f"{r['seeds']} seeds)", flush=True)
    text = table(rows, results)
    print()
    print(text)
    failed = sum(not r["ok"] for r in results)
    print(f"\n{len(results) - failed} of {len(results)} rows pass ({len(seeds)} seeds each)")
    print(f"{len(results) - failed} passed, {failed} failed")
    if a.doc:
        Path(a.doc).write_text(DOC_HEAD + text + f"\n\n{len(results) - failed} of {len(results)} rows pass "
                               f"({datetime.date.today().isoformat()}).\n" + DOC_TAIL)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
