"""Monte Carlo campaigns on Ray: `hfvc sweep SWEEP.yaml --out DIR [--address ADDR] [--workers N]`
(docs/sweeps.md).

A sweep is a base scenario, a number of samples, a master seed, distributions for scenario keys,
derived keys (a physical contact on a link, a posture, a velocity direction, a scale on a
vector), and the checks each run is held to (acceptance bounds and safety checks). Every sample
is drawn from the master seed alone, so sample i is the same on every machine and in every
re-run; every sample is validated with the scenario loader before any run starts.

Each sample is one Ray task that runs the library in-process (hfvc.run, the bindings). Results
land in DIR/samples/NNNNNN.json as they finish (written whole, then renamed); DIR/results.csv
(one row per sample) is rebuilt from them every few seconds and at the end, so pandas reads it
directly. A re-run with the same DIR and SWEEP.yaml skips the samples already done. A sample
that raises, crashes its worker or outlives the timeout is recorded as failed, with the error,
and the sweep goes on. Ctrl-C stops it with DIR consistent: every finished sample is kept, and
the rest run on the next call.

DIR holds only what the sweep writes; a folder that is not a sweep of the same SWEEP.yaml is
refused before anything is written, and a file hfvc wrote that was changed since is never
overwritten.
"""
from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import math
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from .feasibility import task_feasibility
from .stops import FORCE_MARGIN, REST_DWELL, REST_LIMIT, YIELD_LIMIT, names, stops as find_stops, true_force

MARKER = ".hfvc-sweep"
MARKER_HEADER = "hfvc sweep v1"
DISTS = ("uniform", "log_uniform", "normal", "choice", "integer", "seed")
DERIVED = ("contact", "posture", "planar_velocity", "scale")
SAFETY_CHECKS = ("torque", "force_cap", "rest", "finite")


# Every metric runExperiment can report (src/sim/experiment.cpp); a test checks this list against
# the metrics of a line and a circle run, so a bound on a misspelt metric is an error, not ignored.
METRICS = ("engage_delay", "window_samples", "disengaged_in_window", "rms_force_error", "rms_estimate_error",
           "rms_velocity_error", "rms_contact_point_error", "max_contact_point_error", "wrong_link_share",
           "rest_time_after_release", "stop_delay", "max_torque_ratio", "min_joint_margin", "path_slope",
           "path_slope_expected", "path_slope_error", "circle_radius", "circle_radius_expected",
           "circle_radius_error", "circle_laps", "circle_rms_deviation")
BIG = 1e12        # |a distribution's parameter| at most this (wider ranges overflow the generator)
BIG_INT = 2**53   # |an integer distribution's bound| at most this


class SweepError(ValueError):
    """A SWEEP.yaml, a sampled value or an output folder that cannot be used; the message names it."""


# ------------------------------------------------------------------ the specification
def _root(base):
    """The repository of a scenario: the folder its relative paths (and experiments/) are in."""
    import hfvc

    return Path(hfvc.repo_root_of(base))


def _fmt(x):
    return str(int(x)) if math.isfinite(x) and x == int(x) and abs(x) < 1e16 else f"{x:g}"


def _num(where, v, lo=-math.inf, hi=math.inf, integer=False):
    rng = f"[{_fmt(lo)}, {_fmt(hi)}]"
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise SweepError(f"{where}: must be a finite number in {rng} (got {v!r})")
    if integer and int(v) != v:
        raise SweepError(f"{where}: must be an integer in {rng} (got {v!r})")
    if not lo <= v <= hi:
        raise SweepError(f"{where}: must be in {rng} (got {v!r})")
    return int(v) if integer else float(v)


def _keys(where, d, allowed, required=()):
    if not isinstance(d, dict):
        raise SweepError(f"{where}: must be a mapping (got {d!r})")
    for k in d:
        if k not in allowed:
            raise SweepError(f"{where}.{k}: unknown key; allowed: {', '.join(allowed)}")
    for k in required:
        if k not in d:
            raise SweepError(f"{where}: needs '{k}'")


def _dist(where, d):
    """A distribution: 'seed', or {dist: uniform|log_uniform|normal|choice|integer|seed, ...}."""
    if d == "seed":
        d = {"dist": "seed"}
    if not isinstance(d, dict) or "dist" not in d:
        raise SweepError(f"{where}: must be 'seed' or a mapping with dist: one of {', '.join(DISTS)} (got {d!r})")
    kind = d["dist"]
    if kind not in DISTS:
        raise SweepError(f"{where}.dist: must be one of {', '.join(DISTS)} (got {kind!r})")
    if kind in ("uniform", "log_uniform", "integer"):
        _keys(where, d, ("dist", "low", "high"), ("low", "high"))
        big = BIG_INT if kind == "integer" else BIG
        lo = _num(f"{where}.low", d["low"], -big, big, integer=kind == "integer")
        hi = _num(f"{where}.high", d["high"], lo, big, integer=kind == "integer")
        if kind == "log_uniform" and lo <= 0:
            raise SweepError(f"{where}.low: must be > 0 for log_uniform (got {lo:g})")
        return {"dist": kind, "low": lo, "high": hi}
    if kind == "normal":
        _keys(where, d, ("dist", "mean", "std", "low", "high"), ("mean", "std"))
        out = {"dist": kind, "mean": _num(f"{where}.mean", d["mean"], -BIG, BIG),
               "std": _num(f"{where}.std", d["std"], 0, BIG)}
        out["low"] = _num(f"{where}.low", d["low"], -BIG, BIG) if "low" in d else -math.inf
        out["high"] = _num(f"{where}.high", d["high"], max(out["low"], -BIG), BIG) if "high" in d else math.inf
        return out
    if kind == "choice":
        _keys(where, d, ("dist", "values"), ("values",))
        if not isinstance(d["values"], list) or not d["values"]:
            raise SweepError(f"{where}.values: must be a non-empty list (got {d['values']!r})")
        return {"dist": kind, "values": list(d["values"])}
    _keys(where, d, ("dist",))
    return {"dist": "seed"}


def _derived(where, d):
    _keys(where, d, ("kind", "links", "cone_deg", "margin", "max_speed", "keys", "factor", "min_force", "max_force"),
          ("kind",))
    kind = d["kind"]
    if kind not in DERIVED:
        raise SweepError(f"{where}.kind: must be one of {', '.join(DERIVED)} (got {kind!r})")
    if kind == "contact":
        links = d.get("links")
        if not isinstance(links, list) or not links:
            raise SweepError(f"{where}.links: must be a non-empty list of link numbers (got {links!r})")
        return {"kind": kind, "links": [_num(f"{where}.links", k, 1, 1000, integer=True) for k in links],
                "cone_deg": _num(f"{where}.cone_deg", d.get("cone_deg", 30.0), 0, 89)}
    if kind == "posture":
        return {"kind": kind, "margin": _num(f"{where}.margin", d.get("margin", 0.3), 0, 3)}
    if kind == "planar_velocity":
        return {"kind": kind, "max_speed": _num(f"{where}.max_speed", d.get("max_speed", 0.04), 0, 0.5)}
    keys = d.get("keys")
    if not isinstance(keys, list) or not keys or not all(isinstance(k, str) for k in keys):
        raise SweepError(f"{where}.keys: must be a non-empty list of scenario keys (got {keys!r})")
    if "factor" not in d:
        raise SweepError(f"{where}: needs 'factor', a distribution of the scale factor")
    return {"kind": kind, "keys": keys, "factor": _dist(f"{where}.factor", d["factor"])}


def parse_sets(items):
    """`--set KEY=VALUE` strings -> {key: value}, each value read as YAML (as hfvc run reads them)."""
    out = {}
    for item in items or ():
        key, eq, text = str(item).partition("=")
        if not eq or not key.strip():
            raise SweepError(f"--set: expected KEY=VALUE, e.g. controller.control.K_PN=5 (got {item!r})")
        try:
            out[key.strip()] = yaml.safe_load(text)
        except yaml.YAMLError as e:
            raise SweepError(f"--set {key.strip()}: the value {text!r} is not valid YAML: {e}") from None
    return out


def load_spec(path, overrides=None):
    """Reads and checks SWEEP.yaml (every key and value; the scenario keys are checked by
    validate_samples). Returns the normalised spec, with the base scenario's absolute path.
    `overrides` ({key: value}, from `hfvc sweep --set`) are added to the file's `set:` and are part
    of the spec: a folder begun with other values is not resumed. One on a `sample:` key replaces
    the drawn value after the draws, so every other key keeps its value; a derived key is refused."""
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except OSError as e:
        raise SweepError(f"cannot read '{path}': {e.strerror}") from None
    except yaml.YAMLError as e:
        raise SweepError(f"'{path}' is not valid YAML: {e}") from None
    _keys(str(path), raw, ("name", "base", "samples", "seed", "timeout", "sample", "derived", "bounds", "safety",
                           "set", "description", "marks", "maps"), ("base", "samples"))
    base = Path(str(raw["base"]))
    if not base.is_absolute():
        # relative to the sweep file, else to the repository
        cands = [path.resolve().parent / base, Path.cwd() / base]
        base = next((c for c in cands if c.is_file()), cands[0])
    if not base.is_file():
        raise SweepError(f"base: the scenario '{raw['base']}' does not exist (looked at {base})")
    spec = {
        "name": str(raw.get("name", path.stem)),
        "description": str(raw.get("description", "")),
        "base": str(base.resolve()),
        "samples": _num("samples", raw["samples"], 1, 1e7, integer=True),
        "seed": _num("seed", raw.get("seed", 1), 0, 2**32 - 1, integer=True),
        "timeout": _num("timeout", raw.get("timeout", 300), 1, 86400),
        "set": {},
        "sample": {},
        "derived": {},
    }
    fixed = raw.get("set") or {}
    if not isinstance(fixed, dict):
        raise SweepError(f"set: must be a mapping of scenario keys to values (got {fixed!r})")
    spec["set"] = {str(k): v for k, v in fixed.items()}
    sample = raw.get("sample") or {}
    if not isinstance(sample, dict):
        raise SweepError(f"sample: must be a mapping of scenario keys to distributions (got {sample!r})")
    spec["sample"] = {str(k): _dist(f"sample.{k}", v) for k, v in sample.items()}
    derived = raw.get("derived") or {}
    if not isinstance(derived, dict):
        raise SweepError(f"derived: must be a mapping of names to derived keys (got {derived!r})")
    for k in derived:
        if not isinstance(k, str) or not k or "." in k:
            raise SweepError(f"derived: a name must be a word without dots (got {k!r}); it names the derived key")
    # postures first: a contact is drawn at the sample's own initial posture
    order = sorted(derived, key=lambda k: 0 if (isinstance(derived[k], dict) and derived[k].get("kind") == "posture") else 1)
    spec["derived"] = {str(k): _derived(f"derived.{k}", derived[k]) for k in order}
    # the base's contents are part of what a resumed sweep must match
    spec["base_sha256"] = hashlib.sha256(Path(spec["base"]).read_bytes()).hexdigest()
    spec["bounds"] = _bounds(raw.get("bounds", "acceptance"), _root(spec["base"]),
                             ideal=Path(spec["base"]).stem.endswith("_ideal"))
    safety = raw.get("safety", True)
    if safety is True:
        safety = list(SAFETY_CHECKS)
    elif safety is False or safety is None:
        safety = []
    if not isinstance(safety, list) or any(s not in SAFETY_CHECKS for s in safety):
        raise SweepError(f"safety: must be true, false or a list of {', '.join(SAFETY_CHECKS)} (got {safety!r})")
    spec["safety"] = safety
    marks = raw.get("marks") or {}
    if not isinstance(marks, dict):
        raise SweepError(f"marks: must be a mapping of sampled keys to values (got {marks!r})")
    spec["marks"] = {str(k): _num(f"marks.{k}", v) for k, v in marks.items()}
    maps = raw.get("maps") or []
    if not isinstance(maps, list) or not all(isinstance(m, list) and len(m) == 2 and all(isinstance(x, str) for x in m)
                                             for m in maps):
        raise SweepError(f"maps: must be a list of [x key, y key] pairs of sampled keys (got {maps!r})")
    sampled = set(spec["sample"]) | {f"{n}.factor" for n, d in spec["derived"].items() if d["kind"] == "scale"} | \
        {k for d in spec["derived"].values() if d["kind"] == "scale" for k in d["keys"]}
    derived_keys = {"posture": ["robot.q0"], "contact": ["human.link", "human.point", "human.direction"],
                    "planar_velocity": ["reference.nu_d"]}
    for d in spec["derived"].values():
        sampled.update(derived_keys.get(d["kind"], []))
    for m in maps:
        for k in m:
            if k.split("[")[0] not in sampled and k != "|reference.nu_d|":
                raise SweepError(f"maps: '{k}' is not a sampled key; the sampled keys are: {', '.join(sorted(sampled))}")
    spec["maps"] = maps
    derived_out = sampled - set(spec["sample"])
    # sampled keys that a derived draw reads: replacing them after the draws would break the draw
    read = {"robot.q0"} if any(d["kind"] == "contact" for d in spec["derived"].values()) else set()
    read |= {key for d in spec["derived"].values() if d["kind"] == "scale" for key in d["keys"]}
    for k, v in (overrides or {}).items():
        if k in derived_out or k.split("[")[0] in derived_out:
            raise SweepError(f"--set {k}={v!r}: a derived key (drawn together with others, so it cannot be fixed "
                             f"alone); the derived keys are: {', '.join(sorted(derived_out))}")
        if k in spec["sample"] and k in read:
            raise SweepError(f"--set {k}={v!r}: a derived key is drawn from this sampled key's value, so it cannot be "
                             "replaced after the draws; set it in the file's set: instead of sampling it")
        if k in spec["sample"]:
            # drawn as before (the generator's stream is unchanged), then replaced: the same draws otherwise
            spec.setdefault("override", {})[k] = v
        else:
            spec["set"][k] = v
    return spec


def _bounds(b, root, ideal=False):
    if b == "acceptance":
        f = root / "experiments" / "acceptance.yaml"
        if not f.is_file():
            raise SweepError(f"bounds: 'acceptance' means {f}, which does not exist; give the bounds as "
                             "{metric: {op, value}}")
        acc = yaml.safe_load(f.read_text())
        tighten = set(acc.get("tighten", [])) if ideal else set()  # as summarize.py: ideal bases, bound / 10
        return {k: {"op": v["op"], "value": float(v["value"]) / (10.0 if k in tighten else 1.0)}
                for k, v in acc["bounds"].items()}
    if not isinstance(b, dict):
        raise SweepError(f"bounds: must be 'acceptance' or a mapping metric: {{op: '<=' or '>=', value}} (got {b!r})")
    out = {}
    for k, v in b.items():
        if k not in METRICS:
            raise SweepError(f"bounds.{k}: unknown metric; the metrics are: {', '.join(METRICS)}")
        _keys(f"bounds.{k}", v, ("op", "value"), ("op", "value"))
        if v["op"] not in ("<=", ">="):
            raise SweepError(f"bounds.{k}.op: must be '<=' or '>=' (got {v['op']!r})")
        out[str(k)] = {"op": v["op"], "value": _num(f"bounds.{k}.value", v["value"])}
    return out


def spec_hash(spec):
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()


# ------------------------------------------------------------------ sampling
def _draw(rng, d):
    k = d["dist"]
    if k == "uniform":
        return float(rng.uniform(d["low"], d["high"]))
    if k == "log_uniform":
        return float(math.exp(rng.uniform(math.log(d["low"]), math.log(d["high"]))))
    if k == "integer":
        return int(rng.integers(d["low"], d["high"] + 1))
    if k == "normal":
        for _ in range(1000):
            v = float(rng.normal(d["mean"], d["std"]))
            if d["low"] <= v <= d["high"]:
                return v
        raise SweepError(f"a normal({d['mean']:g}, {d['std']:g}) gave no value inside [{d['low']:g}, {d['high']:g}] "
                         "in 1000 draws: the interval holds almost none of its mass")
    if k == "choice":
        return d["values"][int(rng.integers(len(d["values"])))]
    return int(rng.integers(1, 2**31 - 1))  # seed


def _base_value(scenario_yaml, key):
    """The key's value in the base scenario file, else its schema default (as `hfvc params`)."""
    node = scenario_yaml
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            import hfvc

            for p in hfvc.scenario_params():
                if p["key"] == key:
                    return yaml.safe_load(p["default"])
            return None
        node = node[part]
    return node


def draw_samples(spec):
    """Every sample's --set values, drawn from the master seed: sample i uses the generator
    seeded with (master seed, i) only, so it does not depend on the other samples."""
    import hfvc

    base_yaml = yaml.safe_load(Path(spec["base"]).read_text())
    need_model = any(d["kind"] in ("contact", "posture") for d in spec["derived"].values())
    try:
        scenario = hfvc.load(spec["base"], spec["set"]) if need_model else None
    except ValueError as e:
        raise SweepError(f"set: {e}") from None
    samples = []
    for i in range(spec["samples"]):
        rng = np.random.default_rng([spec["seed"], i])
        sets = dict(spec["set"])
        for key, d in spec["sample"].items():
            try:
                sets[key] = _draw(rng, d)
            except SweepError as e:
                raise SweepError(f"sample.{key}: {e}") from None
        for name, d in spec["derived"].items():
            sets.update(_derive(rng, name, d, sets, base_yaml, scenario))
        sets.update(spec.get("override", {}))  # --set on a sampled key: after the draws
        samples.append(sets)
    return samples


def _derive(rng, name, d, sets, base_yaml, scenario):
    import hfvc

    if d["kind"] == "posture":
        model = scenario.model
        lo, hi = np.asarray(model.position_lower), np.asarray(model.position_upper)
        if np.any(hi - lo <= 2 * d["margin"]):
            raise SweepError(f"derived.{name}.margin: {d['margin']} rad leaves no room inside a joint's limits")
        return {"robot.q0": [float(v) for v in rng.uniform(lo + d["margin"], hi - d["margin"])]}
    if d["kind"] == "planar_velocity":
        speed, ang = rng.uniform(0, d["max_speed"]), rng.uniform(0, 2 * math.pi)
        return {"reference.nu_d": [float(speed * math.cos(ang)), float(speed * math.sin(ang))]}
    if d["kind"] == "scale":
        f = float(_draw(rng, d["factor"]))
        out = {}
        for key in d["keys"]:
            v = sets.get(key, _base_value(base_yaml, key))
            if v is None:
                raise SweepError(f"derived.{name}.keys: '{key}' is not a scenario key (hfvc params lists them)")
            nums = v if isinstance(v, list) else [v]
            if not nums or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in nums):
                raise SweepError(f"derived.{name}.keys: '{key}' is not a number or a list of numbers, so it cannot "
                                 f"be scaled (got {v!r})")
            out[key] = [float(x) * f for x in v] if isinstance(v, list) else float(v) * f
        out[f"{name}.factor"] = f
        return out
    # contact: a link, a point on its collision surface at the initial posture, a push in the cone
    q0 = sets.get("robot.q0", _base_value(base_yaml, "robot.q0"))
    q0 = np.asarray(q0 if isinstance(q0, list) else [q0] * scenario.model.n, dtype=float)
    link = int(d["links"][int(rng.integers(len(d["links"])))])
    if link > scenario.model.n:
        raise SweepError(f"derived.{name}.links: link {link} is beyond the robot's {scenario.model.n} links")
    for _ in range(20):
        c = hfvc.sample_contact(scenario.model, q0, link, int(rng.integers(1, 2**31 - 1)), 5.0, 30.0, d["cone_deg"])
        if c is not None:
            f = np.asarray(c["force"])
            return {"human.link": link, "human.point": [float(v) for v in c["point_link"]],
                    "human.direction": [float(v) for v in f / np.linalg.norm(f)]}
    raise SweepError(f"derived.{name}: no reachable point on link {link} at posture {list(q0)}")


def validate_samples(spec, samples):
    """Loads every sample's scenario (the loader of `hfvc validate`); the first error is raised
    with the sample's number and the message of `hfvc validate`."""
    import hfvc
    from tqdm import tqdm

    show = len(samples) >= 500
    for i, sets in enumerate(tqdm(samples, desc="checking the samples", unit="sample", file=sys.stderr,
                                  disable=not show, mininterval=1.0)):
        try:
            hfvc.load(spec["base"], sets)
        except ValueError as e:
            raise SweepError(f"sample {i}: {e}") from None


# ------------------------------------------------------------------ one run, in a worker
def _stops(log):
    """The fault matrix's stops (hfvc.stops), except that a stop never seen at rest too close to
    the end of the log to tell (less than REST_LIMIT + REST_DWELL left) has rest None: unknown."""
    t_end = float(log["t"][-1])
    out = find_stops(log)
    for s in out:
        if math.isinf(s["rest"]) and t_end - s["t"] < REST_LIMIT + REST_DWELL:
            s["rest"] = None
    return out


def joint_limit_stop(log, scenario, stops):
    """The joint (1..n) and the kind ("position" or "speed") of the first joint_limit stop, from
    the measured q and dq of its first stopping row (the cycle the supervisor stopped on); (None, None)
    without one. Position: a joint within min_joint_margin of a limit; else the fastest joint
    relative to its velocity limit."""
    first = next((s for s in stops if s["reason"] == "joint_limit"), None)
    if first is None:
        return None, None
    model, sup = scenario.model, scenario.controller.supervisor
    i = int(np.searchsorted(log["t"], first["t"]))
    n = model.n
    q = np.array([log[f"q{j + 1}"][i] for j in range(n)])
    dq = np.array([log[f"dq{j + 1}"][i] for j in range(n)])
    margin = np.minimum(np.asarray(model.position_upper) - q, q - np.asarray(model.position_lower))
    if margin.min() <= sup.min_joint_margin + 1e-9:
        return int(np.argmin(margin)) + 1, "position"
    limit = np.asarray(model.velocity_limit)
    ratio = np.where(limit > 0, np.abs(dq) / np.where(limit > 0, limit, 1.0), 0.0)
    return int(np.argmax(ratio)) + 1, "speed"


def evaluate(result, scenario, spec):
    """The row of one finished run: every metric, the bound and safety checks, the stops."""
    log, metrics = result["log"], result["metrics"]
    row = {f"metric.{k}": (float(v) if v is not None and math.isfinite(v) else None) for k, v in metrics.items()}
    stops = _stops(log)
    state = log["state"].astype(int)
    engaged = bool((state == 1).any())
    row["engaged"] = engaged
    row["stop_reasons"] = ";".join(s["reason"] for s in stops)
    row["stop_joint"], row["stop_joint_kind"] = joint_limit_stop(log, scenario, stops)
    row["max_rest_after_stop"] = max((s["rest"] for s in stops if s["rest"] is not None), default=0.0)
    force = true_force(log)
    row["max_true_force"] = float(np.nanmax(force))
    row["max_torque_ratio_log"] = float(np.nanmax(log["tau_ratio"]))
    cap = float(scenario.controller.supervisor.max_force)
    failed = []
    if "torque" in spec["safety"] and row["max_torque_ratio_log"] > 1.0 + 1e-9:
        failed.append(f"safety.torque: ratio {row['max_torque_ratio_log']:.3f} > 1")
    if "force_cap" in spec["safety"]:
        # The robot cannot bound what a person does: a stiff hand's extra push on a holding arm can
        # exceed any cap. What it must do is not push beyond the cap itself: above cap + 10 %, it
        # is out of engagement within YIELD_LIMIT of the crossing (the fault matrix's rule).
        over = force > FORCE_MARGIN * cap
        t = log["t"]
        starts = np.flatnonzero(over & ~np.concatenate(([False], over[:-1])))
        for i in starts:
            j = i + (np.argmax(~over[i:]) if (~over[i:]).any() else len(over) - i)
            late = (state[i:j] == 1) & (t[i:j] - t[i] > YIELD_LIMIT)
            if late.any():
                failed.append(f"safety.force_cap: true force {force[i:j].max():.1f} N > "
                              f"{FORCE_MARGIN * cap:.1f} N and still engaged {1e3 * (t[i:j][late][-1] - t[i]):.0f} ms "
                              f"after the crossing at {t[i]:.2f} s")
                break
    if "rest" in spec["safety"]:
        for s in stops:
            if s["rest"] is not None and s["rest"] > REST_LIMIT:
                failed.append(f"safety.rest: not at rest {s['rest']:.3f} s after the {s['reason']} stop at {s['t']:.2f} s")
    if "finite" in spec["safety"]:
        for k in ("tau1", "F_norm", "F2_norm", "Fhat_norm", "q1"):
            if k in log and not np.all(np.isfinite(log[k])):
                failed.append(f"safety.finite: {k} has a non-finite value")
    row["safety_ok"] = not failed
    # The task ran to its end: engaged, and no stop before the extra push or the release (a stop
    # after them is the robot yielding to the push, as designed). A run that stopped early is not
    # complete, whatever its RMS errors over the rest of the window say.
    end = _task_end(result)
    early = [s for s in stops if s["t"] < end - 1e-9]
    row["completed"] = bool((state[log["t"] < end] == 1).any()) and not early  # engaged within the task
    if not engaged:
        failed.append("task: never engaged")
    elif early:
        failed.append(f"task: stopped on {early[0]['reason']} at {early[0]['t']:.2f} s, before the end of the task ({end:.2f} s)")
    elif not row["completed"]:
        failed.append(f"task: engaged only after the end of the task ({end:.2f} s)")
    for k, b in spec["bounds"].items():
        v = row.get(f"metric.{k}")
        if f"metric.{k}" not in row:
            continue  # the metric does not apply (a circle bound on a line)
        ok = v is not None and (v <= b["value"] if b["op"] == "<=" else v >= b["value"])
        row[f"bound.{k}"] = ok
        if not ok:
            failed.append(f"bound.{k}: {'not computed' if v is None else f'{v:.4g}'} (bound {b['op']} {b['value']:g})")
    row["bounds_ok"] = all(row.get(f"bound.{k}", True) for k in spec["bounds"])
    row["checks_failed"] = "; ".join(failed)
    row["ok"] = not failed
    row["cause"] = _cause(row, early, log, scenario, failed)
    return row



def _task_end(result):
    """[s] the end of the task: the first of the extra push and the release (inf: neither)."""
    ends = [result["events"].get(k) for k in ("t_extra_push", "t_release")]
    return min((e for e in ends if e is not None), default=math.inf)


def _cause(row, early, log, scenario, failed):
    """One line: why the run is not within every check ("" if it is)."""
    if not failed:
        return ""
    safety = [f.split(":")[0] for f in failed if f.startswith("safety.")]
    if safety:
        return "unsafe: " + ", ".join(sorted(set(safety)))
    if not row["engaged"]:
        blockers = log["engage_blocker"].astype(int)
        pushing = (log["Fhat_norm"] > scenario.controller.supervisor.engage_force) & (blockers > 0)
        codes = blockers[pushing] if pushing.any() else blockers[blockers > 0]
        return "never engaged: " + (names()["engage_blocker"][int(np.bincount(codes).argmax())] if len(codes) else "force below threshold")
    # a stop before the end of the task (early, from evaluate) ended it; one after it is the robot
    # yielding to the push, as designed, and is not the cause
    if early:
        return "safe stop before the end of the task: " + early[0]["reason"]
    if not row.get("metric.window_samples"):
        return "engaged too late: no samples in the metrics' window (engagement + 1 s to the extra push)"
    return "completed outside the bounds: " + ", ".join(f.split(":")[0].replace("bound.", "") for f in failed)


def task_varies(spec):
    """The task differs between samples: a derived contact, posture or velocity is drawn."""
    return any(d["kind"] in ("contact", "posture", "planar_velocity") for d in spec["derived"].values())


def run_sample(base, sets, spec):
    """One sample, in-process: load, run, evaluate (the log stays in the worker)."""
    import hfvc

    t0 = time.perf_counter()
    scenario = hfvc.load(base, sets)
    result = hfvc.run_scenario(scenario)
    row = evaluate(result, scenario, spec)
    # the drawn task's kinematic feasibility (ground truth, for the report only: hfvc.feasibility):
    # a property of the draw, so its path starts at the hand's arrival, not at the run's engagement
    # (0.1-0.2 s later: the check asks up to 8 mm more). Only when the task is drawn: a sweep of the
    # seeds alone asks every sample the same task, and a long one (experiment 2's 41 s circle)
    # takes seconds to check. An error in it leaves the run's row intact, feasibility unknown.
    if task_varies(spec):
        try:
            task = task_feasibility(scenario)
            row["feasible"] = task.pop("feasible")
            row.update({f"task.{k}": v for k, v in task.items()})
        except Exception as e:  # noqa: BLE001 (recorded, never fatal to a finished run)
            row["feasible"] = None
            row["task.reason"] = f"error: {type(e).__name__}: {e}"
    row["sim_wall_time"] = float(result["wall_time"])
    row["wall_time"] = time.perf_counter() - t0
    return row


# ------------------------------------------------------------------ the output folder
class SweepDir:
    """DIR of a sweep: new (or empty), or an earlier sweep of the same SWEEP.yaml. It holds the
    marker, samples/NNNNNN.json, results.csv, report.html and figures/. Files are written whole
    (temporary + rename); a file hfvc wrote is overwritten only if it is still what hfvc wrote
    (its SHA-256 is in the marker's manifest)."""

    def __init__(self, path, spec):
        self.path = Path(path).resolve()
        self.hash = spec_hash(spec)
        self.manifest = {}
        marker = self.path / MARKER
        if self.path.exists() and not self.path.is_dir():
            raise SweepError(f"output folder '{self.path}': exists and is not a folder; hfvc would not replace it")
        if self.path.is_dir() and any(self.path.iterdir()):
            if not marker.is_file():
                raise SweepError(f"output folder '{self.path}': exists and is not an hfvc sweep (no {MARKER}); "
                                 "choose another --out, or move the folder away")
            try:
                m = json.loads(marker.read_text())
            except ValueError:
                raise SweepError(f"output folder '{self.path}': its {MARKER} is not an hfvc sweep marker") from None
            if m.get("header") != MARKER_HEADER:
                raise SweepError(f"output folder '{self.path}': its {MARKER} is not an hfvc sweep marker")
            if m.get("spec_sha256") != self.hash:
                old = m.get("spec") or {}
                was = {**old.get("set", {}), **old.get("override", {})}
                now = {**spec.get("set", {}), **spec.get("override", {})}
                if old and {k: v for k, v in old.items() if k not in ("set", "override")} == \
                        {k: v for k, v in spec.items() if k not in ("set", "override")}:
                    diff = sorted(k for k in set(was) | set(now) if was.get(k, "(unset)") != now.get(k, "(unset)"))
                    raise SweepError(f"output folder '{self.path}': holds this sweep with other fixed values (set: and "
                                     "--set): " + "; ".join(f"{k}: {was.get(k, '(unset)')!r} there, "
                                                            f"{now.get(k, '(unset)')!r} now" for k in diff) +
                                     ". Resume with the same --set, or choose another --out")
                raise SweepError(f"output folder '{self.path}': holds a sweep of another SWEEP.yaml ({m.get('name')}, "
                                 "or the same file changed since); a sweep resumes only with the same file. "
                                 "Choose another --out")
            self.manifest = m.get("files", {})
            # every file hfvc will write again must still be what it wrote: checked before any run
            for rel, sha in self.manifest.items():
                f = self.path / rel
                if rel.startswith("samples/") or not (f.exists() or f.is_symlink()):
                    continue
                if f.is_symlink() or not f.is_file() or hashlib.sha256(f.read_bytes()).hexdigest() != sha:
                    raise SweepError(f"'{f}' changed since this sweep wrote it; hfvc does not overwrite it. "
                                     "Move it away, or choose another --out")
        (self.path / "samples").mkdir(parents=True, exist_ok=True)
        (self.path / "figures").mkdir(exist_ok=True)
        self.spec = spec
        self._write_marker()

    def _write_marker(self):
        data = {"header": MARKER_HEADER, "name": self.spec["name"], "spec_sha256": self.hash, "spec": self.spec,
                "files": self.manifest}
        tmp = self.path / (MARKER + ".tmp")
        tmp.write_text(json.dumps(data, indent=1, sort_keys=True))
        os.replace(tmp, self.path / MARKER)

    def write(self, rel, data: bytes):
        """Writes DIR/rel whole; refuses to replace a file hfvc did not write or that changed."""
        target = self.path / rel
        if target.exists() or target.is_symlink():
            known = self.manifest.get(rel)
            if target.is_symlink() or not target.is_file() or known is None or \
                    hashlib.sha256(target.read_bytes()).hexdigest() != known:
                raise SweepError(f"'{target}' was not written by this sweep, or was changed since; hfvc does not "
                                 "overwrite it. Move it away")
        tmp = target.with_name(f".{target.name}.tmp-{os.getpid()}")
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
        self.manifest[rel] = hashlib.sha256(data).hexdigest()
        if not rel.startswith("samples/"):
            self._write_marker()

    def done(self, samples):
        """The samples already finished: samples/NNNNNN.json for NNNNNN < the sample count. Each
        must be whole, be what this sweep wrote (its SHA-256, if the marker has it), and hold
        exactly this sweep's draw for its number; else the sweep refuses to start. Other files
        there are left alone."""
        out = {}
        for p in sorted((self.path / "samples").glob("*.json")):
            if len(p.stem) != 6 or not p.stem.isdigit() or int(p.stem) >= len(samples) or not p.is_file():
                continue  # not one of this sweep's names: someone else's, left alone
            i, rel, data = int(p.stem), f"samples/{p.name}", p.read_bytes()
            sha = hashlib.sha256(data).hexdigest()
            known = self.manifest.get(rel)
            if known is not None and known != sha:
                raise SweepError(f"'{p}' changed since this sweep wrote it; hfvc neither uses nor overwrites it. "
                                 "Move it away to run that sample again")
            try:
                row = json.loads(data)
                ok = (isinstance(row, dict) and row.get("sample") == i and row.get("status") in ("done", "failed", "timeout")
                      and row.get("sets") == json.loads(json.dumps(samples[i])))
            except ValueError:
                ok = False
            if not ok:
                raise SweepError(f"'{p}' is not sample {i} of this sweep (unreadable, or drawn otherwise); hfvc "
                                 "neither uses nor overwrites it. Move it away to run that sample again")
            self.manifest[rel] = sha
            out[i] = row
        return out

    def write_sample(self, row):
        self.write(f"samples/{row['sample']:06d}.json", json.dumps(row, sort_keys=True).encode())


def flat(v):
    return json.dumps(v) if isinstance(v, (list, dict)) else v


def results_csv(rows, spec):
    """One row per sample: its number, status, error, the sampled values, every metric and check."""
    keys = ["sample", "status", "error", "ok", "safety_ok", "bounds_ok", "engaged", "completed", "feasible", "cause",
            "checks_failed", "stop_reasons", "stop_joint", "stop_joint_kind",
            "wall_time", "sim_wall_time", "max_true_force", "max_rest_after_stop", "max_torque_ratio_log"]
    sampled = sorted({k for r in rows for k in r.get("sets", {})})
    rest = sorted({k for r in rows for k in r if k.startswith(("metric.", "bound.", "task."))})
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(keys + [f"set.{k}" for k in sampled] + rest)
    for r in sorted(rows, key=lambda r: r["sample"]):
        w.writerow([flat(r.get(k)) for k in keys] + [flat(r.get("sets", {}).get(k)) for k in sampled] +
                   [flat(r.get(k)) for k in rest])
    return buf.getvalue().encode()


# ------------------------------------------------------------------ the driver
class Progress:
    """done / total, the failure count and the ETA (tqdm, on stderr)."""

    def __init__(self, total, done, failed):
        from tqdm import tqdm

        self.failed = failed
        self.bar = tqdm(total=total, initial=done, unit="sample", dynamic_ncols=True, file=sys.stderr,
                        mininterval=0.5 if sys.stderr.isatty() else 10.0)
        self.bar.set_postfix(failed=failed, refresh=False)

    def step(self, failed):
        self.failed += failed
        self.bar.set_postfix(failed=self.failed, refresh=False)
        self.bar.update(1)

    def close(self):
        self.bar.close()


def replay_command(spec, sets):
    import shlex

    root = str(_root(spec["base"]))
    base = os.path.relpath(spec["base"], root) if spec["base"].startswith(root + os.sep) else spec["base"]
    parts = ["./build/hfvc", "run", base, "--out", "out/replay"]
    for k, v in sets.items():
        if k.endswith(".factor") and k.split(".")[0] in spec["derived"]:
            continue  # a derived scale's factor is in the scaled keys' values
        parts += ["--set", f"{k}={json.dumps(v) if isinstance(v, (list, dict)) else repr(v) if isinstance(v, float) else v}"]
    return " ".join(shlex.quote(p) for p in parts)


def scenario_sets(sets, spec):
    """The --set values of a sample, without the derived scale factors (which are not scenario keys)."""
    return {k: v for k, v in sets.items() if not (k.endswith(".factor") and k.split(".")[0] in spec["derived"])}


def run_sweep(spec_path, out, address=None, workers=None, quiet=False, task=None, overrides=None):
    """Runs (or resumes) the sweep. Returns (rows, interrupted). `task` replaces run_sample (tests);
    `overrides` are fixed scenario values ({key: value}: `hfvc sweep --set`)."""
    spec = load_spec(spec_path, overrides)
    if overrides:
        import hfvc

        try:  # the --set values alone on the base: their errors named as theirs
            hfvc.load(spec["base"], dict(overrides))
        except ValueError as e:
            raise SweepError(f"--set: {e}") from None
    samples = draw_samples(spec)
    validate_samples(spec, [scenario_sets(s, spec) for s in samples])
    d = SweepDir(out, spec)
    rows = d.done(samples)
    todo = [i for i in range(spec["samples"]) if i not in rows]
    prog = Progress(spec["samples"], len(rows), sum(1 for r in rows.values() if r["status"] != "done"))
    interrupted = False
    if todo:
        import ray

        if not ray.is_initialized():
            kw = {"address": address} if address else {"num_cpus": workers or os.cpu_count(),
                                                         "include_dashboard": False}
            ray.init(log_to_driver=False, logging_level="ERROR", configure_logging=True, **kw)
        n_slots = workers or int(ray.cluster_resources().get("CPU", 1))
        remote = ray.remote(num_cpus=1, max_retries=0)(task or run_sample)
        pending = {}  # ref -> (sample, start time)
        queue = list(todo)
        last_csv = time.monotonic()
        old_handler = signal.getsignal(signal.SIGINT)
        stop = {"now": False}

        def on_sigint(signum, frame):
            stop["now"] = True

        signal.signal(signal.SIGINT, on_sigint)
        try:
            while (queue or pending) and not stop["now"]:
                while queue and len(pending) < n_slots:
                    i = queue.pop(0)
                    sets = scenario_sets(samples[i], spec)
                    pending[remote.remote(spec["base"], sets, spec)] = (i, time.monotonic())
                ready, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)
                now = time.monotonic()
                finished = []
                for ref in ready:
                    i, t0 = pending.pop(ref)
                    try:
                        row = ray.get(ref)
                        row.update(status="done", error="")
                    except Exception as e:  # noqa: BLE001 - any failure of a sample is recorded, never fatal
                        row = {"status": "failed", "error": _short_error(e), "ok": False, "wall_time": now - t0,
                               "cause": "did not run: raised or crashed"}
                    finished.append((i, row))
                for ref, (i, t0) in list(pending.items()):
                    if now - t0 > spec["timeout"]:
                        ray.cancel(ref, force=True)
                        pending.pop(ref)
                        finished.append((i, {"status": "timeout", "ok": False, "wall_time": now - t0,
                                             "cause": "did not run: timeout",
                                             "error": f"timeout: no result within {spec['timeout']:g} s"}))
                for i, row in finished:
                    row["sample"] = i
                    row["sets"] = samples[i]
                    d.write_sample(row)
                    rows[i] = row
                    prog.step(row["status"] != "done")
                if now - last_csv > 5.0:
                    d.write("results.csv", results_csv(list(rows.values()), spec))
                    last_csv = now
        finally:
            signal.signal(signal.SIGINT, old_handler)
            for ref in pending:
                ray.cancel(ref, force=True)
            interrupted = stop["now"]
    prog.close()
    d.write("results.csv", results_csv(list(rows.values()), spec))
    return d, spec, rows, interrupted


def _short_error(e):
    """The last line of a task's error (its exception), plus its type."""
    text = str(e).strip()
    lines = [ln for ln in text.splitlines() if ln.strip()]
    cause = getattr(e, "cause", None)
    if cause is not None:
        return f"{type(cause).__name__}: {cause}"
    return lines[-1] if lines else type(e).__name__


def main(argv=None):
    p = argparse.ArgumentParser(prog="hfvc sweep", description="Monte Carlo campaign of an hfvc scenario on Ray "
                                "(docs/sweeps.md)")
    p.add_argument("sweep", help="SWEEP.yaml")
    p.add_argument("--out", required=True, help="output folder (new, or an earlier sweep of the same file)")
    p.add_argument("--address", help="a Ray cluster's address (default: a local Ray with --workers CPUs)")
    p.add_argument("--workers", type=int, help="parallel runs (default: the CPUs of this machine or the cluster)")
    p.add_argument("--no-report", action="store_true", help="skip report.html")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a fixed scenario value for every sample, added to the file's set: (repeatable), "
                        "e.g. --set controller.control.K_PN=50 to compare a variant")
    a = p.parse_args(argv)
    if a.workers is not None and not 1 <= a.workers <= 4096:
        print(f"hfvc sweep: --workers must be in [1, 4096] (got {a.workers})", file=sys.stderr)
        return 2
    try:
        d, spec, rows, interrupted = run_sweep(a.sweep, a.out, a.address, a.workers, overrides=parse_sets(a.set))
    except SweepError as e:
        print(f"hfvc sweep: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hfvc sweep: interrupted before any sample ran; nothing was written", file=sys.stderr)
        return 130
    from .sweep_report import text_summary, write_report

    if not a.no_report:
        write_report(d, spec, list(rows.values()))
    if rows:
        print(text_summary(spec, list(rows.values())))
    n_ok = sum(1 for r in rows.values() if r.get("ok"))
    n_fail = sum(1 for r in rows.values() if r["status"] != "done")
    print(f"{spec['name']}: {len(rows)}/{spec['samples']} samples, {n_ok} within every check, {n_fail} failed to run"
          f"{' (interrupted: run the same command to resume)' if interrupted else ''}; results in {d.path}")
    return 130 if interrupted else 0


if __name__ == "__main__":
    sys.exit(main())
