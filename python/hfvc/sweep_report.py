"""The report of a sweep (docs/sweeps.md#report): DIR/report.html, self-contained (the figures are
embedded), and the same figures as DIR/figures/*.png.

- the success rate of each check (every bound, the safety checks, all of them), with its 95 %
  Wilson interval;
- the ECDF of every metric, with its bound drawn on it;
- the worst normalised bound excess of each sample against each sampled value, failures in red;
- the failing samples, each with the one-line `hfvc run` command that replays it exactly.
"""
from __future__ import annotations

import base64
import html
import io
import json
import math

import numpy as np

MAX_FAIL_ROWS = 500


def wilson(k, n, z=1.959963984540054):
    """The 95 % Wilson score interval of k successes in n trials."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, mid - half), min(1.0, mid + half))


def excess(v, b):
    """How far a metric is beyond its bound, in units of the bound (of 1 when the bound is 0):
    > 0 fails. None (a metric that could not be computed) counts as a failure (+inf)."""
    if v is None or not math.isfinite(v):
        return math.inf
    scale = abs(b["value"]) if b["value"] != 0 else 1.0
    return (v - b["value"]) / scale if b["op"] == "<=" else (b["value"] - v) / scale


def worst_excess(row, bounds):
    """The largest excess over the bounds that apply. A bound of 0 (disengaged_in_window <= 0,
    min_joint_margin >= 0) counts only when it fails: at 0 it would say "at the bound" of every run."""
    vals = []
    for k, b in bounds.items():
        if f"bound.{k}" not in row:
            continue
        x = excess(row.get(f"metric.{k}"), b)
        if b["value"] != 0 or x > 0:
            vals.append(x)
    return max(vals) if vals else math.nan


def sampled_scalars(rows, spec):
    """Every sampled value as scalar series: numbers as they are, vectors by component, the speed
    of a planar velocity. Seeds are left out (their value carries no order), and so are the keys
    a derived scale multiplies (their factor is shown instead)."""
    skip = {k for k, d in spec["sample"].items() if d["dist"] == "seed"}
    for d in spec["derived"].values():
        if d["kind"] == "scale":
            skip.update(d["keys"])
    out = {}
    for r in rows:
        for k, v in r.get("sets", {}).items():
            if k in skip:
                continue
            if k == "reference.nu_d" and isinstance(v, list) and len(v) == 2:
                out.setdefault("|reference.nu_d|", {})[r["sample"]] = math.hypot(*v)
            if isinstance(v, bool) or isinstance(v, str):
                continue
            if isinstance(v, (int, float)):
                out.setdefault(k, {})[r["sample"]] = float(v)
            elif isinstance(v, list) and all(isinstance(x, (int, float)) for x in v):
                for j, x in enumerate(v):
                    out.setdefault(f"{k}[{j}]", {})[r["sample"]] = float(x)
    if not out and skip:  # only seeds were sampled: show them, for want of anything else
        for r in rows:
            for k in skip:
                v = r.get("sets", {}).get(k)
                if isinstance(v, (int, float)) and not isinstance(v, bool):
                    out.setdefault(k, {})[r["sample"]] = float(v)
    # a value that never changes says nothing about where failures live
    return {k: s for k, s in out.items() if len(set(s.values())) > 1}


def _png(fig):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    return buf.getvalue()


def figures(spec, rows):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figs = {}
    done = [r for r in rows if r["status"] == "done"]
    bounds = spec["bounds"]
    metrics = sorted({k[len("metric."):] for r in done for k in r if k.startswith("metric.")})
    if metrics:
        cols = 4
        nrow = math.ceil(len(metrics) / cols)
        fig, axs = plt.subplots(nrow, cols, figsize=(4.2 * cols, 2.8 * nrow), squeeze=False)
        for ax, m in zip(axs.flat, metrics):
            v = np.array([r.get(f"metric.{m}") for r in done], dtype=float)
            fin = np.sort(v[np.isfinite(v)])
            if len(fin):
                ax.step(fin, np.arange(1, len(fin) + 1) / len(v), where="post", linewidth=1.0)
            if m in bounds:
                ax.axvline(bounds[m]["value"], color="r", linestyle="--", linewidth=1.0,
                           label=f"bound {bounds[m]['op']} {bounds[m]['value']:g}")
                ax.legend(fontsize=7, loc="lower right")
            miss = int(np.sum(~np.isfinite(v)))
            ax.set_title(m + (f"  ({miss} not computed)" if miss else ""), fontsize=8)
            ax.set_ylim(0, 1.02)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
        for ax in list(axs.flat)[len(metrics):]:
            ax.axis("off")
        fig.suptitle(f"{spec['name']}: ECDF of every metric over {len(done)} runs (red: the bound)", fontsize=10)
        fig.tight_layout(rect=(0, 0, 1, 0.97))
        figs["metrics_ecdf.png"] = _png(fig)
        plt.close(fig)

    keys = sampled_scalars(rows, spec)
    if keys and done and bounds:
        worst = {r["sample"]: worst_excess(r, bounds) for r in done}
        cols = 4
        names = sorted(keys)
        nrow = math.ceil(len(names) / cols)
        fig, axs = plt.subplots(nrow, cols, figsize=(4.2 * cols, 2.8 * nrow), squeeze=False)
        for ax, k in zip(axs.flat, names):
            xs = np.array([keys[k].get(s, math.nan) for s in worst])
            ys = np.array(list(worst.values()))
            ok = np.array([r.get("ok", False) for r in done])
            shown = np.clip(ys, -2, 2)  # an excess beyond +-2 bounds is drawn at the edge
            ax.scatter(xs[ok], shown[ok], s=8, color="tab:blue", label="within every check")
            ax.scatter(xs[~ok], shown[~ok], s=10, color="tab:red", label="a check failed")
            ax.axhline(0, color="k", linewidth=0.8)
            if k in spec.get("marks", {}):
                ax.axvline(spec["marks"][k], color="g", linestyle="--", linewidth=1.0, label="marked")
            ax.set_title(k, fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
        axs.flat[0].legend(fontsize=7)
        for ax in list(axs.flat)[len(names):]:
            ax.axis("off")
        fig.suptitle(f"{spec['name']}: the worst normalised bound excess of each run (> 0 fails; clipped to +-2) "
                     "against each sampled value", fontsize=10)
        fig.tight_layout(rect=(0, 0, 1, 0.97))
        figs["worst_vs_sampled.png"] = _png(fig)
        plt.close(fig)
    # maps: two sampled keys against each other, each run coloured by pass / fail, the marks drawn
    for xk, yk in spec.get("maps", []):
        if xk not in keys or yk not in keys:
            continue
        ok = {r["sample"]: bool(r.get("ok")) for r in done}
        xs = np.array([keys[xk].get(s, math.nan) for s in ok])
        ys = np.array([keys[yk].get(s, math.nan) for s in ok])
        good = np.array(list(ok.values()))
        fig, ax = plt.subplots(figsize=(6.5, 5))
        ax.scatter(xs[good], ys[good], s=14, color="tab:blue", label="within every check")
        ax.scatter(xs[~good], ys[~good], s=14, color="tab:red", marker="x", label="a check failed")
        for key, line in ((xk, ax.axvline), (yk, ax.axhline)):
            if key in spec.get("marks", {}):
                line(spec["marks"][key], color="g", linestyle="--", linewidth=1.2, label=f"{key} = {spec['marks'][key]:g}")
        for key, setter in ((xk, ax.set_xscale), (yk, ax.set_yscale)):
            d = spec["sample"].get(key)
            if d and d["dist"] == "log_uniform":
                setter("log")
        ax.set_xlabel(xk)
        ax.set_ylabel(yk)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
        ax.set_title(f"{spec['name']}: {yk} against {xk}", fontsize=10)
        fig.tight_layout()
        figs[f"map_{xk}_{yk}.png".replace("/", "_")] = _png(fig)
        plt.close(fig)
    return figs


def check_rates(spec, rows):
    """(check, passed, of, low, high) for every bound, the safety checks, and all checks. A sample
    that did not run (failed or timed out) counts against every check."""
    n = len(rows)
    out = []
    for k in spec["bounds"]:
        applicable = [r for r in rows if r["status"] != "done" or f"bound.{k}" in r]
        if not any(f"bound.{k}" in r for r in rows):
            continue
        passed = sum(1 for r in applicable if r.get(f"bound.{k}") is True)
        out.append((f"bound {k} {spec['bounds'][k]['op']} {spec['bounds'][k]['value']:g}", passed, len(applicable)))
    if spec["safety"]:
        out.append(("safety (" + ", ".join(spec["safety"]) + ")", sum(1 for r in rows if r.get("safety_ok") is True), n))
    out.append(("ran to the end (no error, no timeout)", sum(1 for r in rows if r["status"] == "done"), n))
    out.append(("engaged", sum(1 for r in rows if r.get("engaged") is True), n))
    out.append(("completed the task (engaged, no stop before its end)", sum(1 for r in rows if r.get("completed") is True), n))
    out.append(("every check", sum(1 for r in rows if r.get("ok") is True), n))
    # the drawn task's kinematic feasibility (hfvc.feasibility), over the samples whose feasibility is known: a run that did not finish, or a row of an older
    # folder, has none, and is left out of both (and counted in the first's name)
    known = [r for r in rows if r.get("feasible") in (True, False)]
    if known:
        feasible = [r for r in known if r["feasible"]]
        unknown = f"; {n - len(known)} unknown, left out" if len(known) < n else ""
        out.append((f"kinematically feasible task (hfvc.feasibility{unknown})", len(feasible), len(known)))
        out.append(("every check, over the feasible tasks", sum(1 for r in feasible if r.get("ok") is True), len(feasible)))
    return [(name, k, m, *wilson(k, m)) for name, k, m in out]


def failure_causes(rows):
    """(cause, samples, of which the drawn task was kinematically infeasible), most frequent first."""
    causes = {}
    for r in rows:
        if not r.get("ok"):
            c = causes.setdefault(r.get("cause") or "unknown", [0, 0])
            c[0] += 1
            c[1] += r.get("feasible") is False
    return [(c, k, inf) for c, (k, inf) in sorted(causes.items(), key=lambda x: -x[1][0])]


def worst_cases(spec, rows):
    """The worst sample of each bounded metric: (metric, value, sample, runs where it was not
    computed). A metric not computed (None: e.g. no samples in the window) fails its bound, and
    is counted apart from the worst value."""
    out = []
    for k, b in spec["bounds"].items():
        vals = [(r.get(f"metric.{k}"), r["sample"]) for r in rows if r["status"] == "done" and f"metric.{k}" in r]
        missing = sum(1 for v, _ in vals if v is None)
        vals = [(v, s) for v, s in vals if v is not None]
        if not vals and not missing:
            continue
        v, s = (max(vals) if b["op"] == "<=" else min(vals)) if vals else (math.nan, None)
        out.append((k, v, s, missing))
    return out


def _pct(k, m):
    return f"{100 * k / m:.1f} %" if m else "–"


def _ci(lo, hi):
    return f"[{100 * lo:.1f} %, {100 * hi:.1f} %]" if math.isfinite(lo) else "–"


def write_report(d, spec, rows):
    """Writes DIR/figures/*.png and DIR/report.html."""
    from .sweep import replay_command, scenario_sets

    figs = figures(spec, rows)
    for name, data in figs.items():
        d.write(f"figures/{name}", data)
    e = html.escape
    rates = check_rates(spec, rows)
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>hfvc sweep {e(spec['name'])}</title>",
        "<style>body{font-family:sans-serif;margin:24px;max-width:1400px}table{border-collapse:collapse;"
        "font-size:13px}td,th{border:1px solid #ccc;padding:3px 7px;text-align:left}th{background:#f0f0f0}"
        "code{font-size:11px;word-break:break-all}.bad{color:#b00}img{max-width:100%}</style>",
        "</head><body>",
        f"<h1>Sweep {e(spec['name'])}</h1>",
        f"<p>{e(spec['description'])}</p>" if spec["description"] else "",
        f"<p>Base scenario <code>{e(spec['base'])}</code>; {len(rows)} of {spec['samples']} samples done; "
        f"master seed {spec['seed']}.</p>",
        (f"<p>Fixed for every sample (<code>set:</code> and <code>--set</code>): <code>"
         f"{e(', '.join(f'{k}={v}' for k, v in {**spec['set'], **spec.get('override', {})}.items()))}</code></p>")
        if spec["set"] or spec.get("override") else "",
        "<h2>Success rates (95 % Wilson interval)</h2><table><tr><th>check</th><th>passed</th><th>rate</th>"
        "<th>95 % interval</th></tr>",
    ]
    for name, k, m, lo, hi in rates:
        cls = " class='bad'" if k < m else ""
        parts.append(f"<tr{cls}><td>{e(name)}</td><td>{k} / {m}</td><td>{_pct(k, m)}</td><td>{_ci(lo, hi)}</td></tr>")
    parts.append("</table><h2>Worst sample of each bounded metric</h2><table><tr><th>metric</th><th>worst</th>"
                 "<th>bound</th><th>sample</th><th>not computed (fails)</th></tr>")
    for k, v, s, missing in worst_cases(spec, rows):
        b = spec["bounds"][k]
        cls = " class='bad'" if missing else ""
        parts.append(f"<tr{cls}><td>{e(k)}</td><td>{v:.4g}</td><td>{b['op']} {b['value']:g}</td><td>{s}</td>"
                     f"<td>{missing}</td></tr>")
    parts.append("</table>")
    titled = [("metrics_ecdf.png", "Every metric"), ("worst_vs_sampled.png", "Where failures live")]
    titled += [(n, "Map: " + n[4:-4].replace("_", " ")) for n in figs if n.startswith("map_")]
    for name, title in titled:
        if name in figs:
            b64 = base64.b64encode(figs[name]).decode()
            parts.append(f"<h2>{title}</h2><img alt='{name}' src='data:image/png;base64,{b64}'>")
    failing = sorted((r for r in rows if not r.get("ok")), key=lambda r: r["sample"])
    causes = failure_causes(rows)
    if causes:
        parts.append("<h2>Failures by cause</h2><table><tr><th>cause</th><th>samples</th><th>share</th>"
                     "<th>of which the task was infeasible</th></tr>")
        for c, k, inf in causes:
            parts.append(f"<tr><td>{e(c)}</td><td>{k}</td><td>{100 * k / len(rows):.1f} %</td><td>{inf}</td></tr>")
        parts.append("</table>")
    parts.append(f"<h2>Failing samples ({len(failing)})</h2>")
    if failing:
        parts.append("<table><tr><th>sample</th><th>status</th><th>cause</th><th>checks</th><th>replay</th></tr>")
        for r in failing[:MAX_FAIL_ROWS]:
            why = r.get("error") or r.get("checks_failed") or ""
            cmd = replay_command(spec, scenario_sets(r.get("sets", {}), spec))
            parts.append(f"<tr><td>{r['sample']}</td><td>{e(r['status'])}</td><td>{e(r.get('cause', ''))}</td>"
                         f"<td>{e(why)}</td><td><code>{e(cmd)}</code></td></tr>")
        parts.append("</table>")
        if len(failing) > MAX_FAIL_ROWS:
            parts.append(f"<p>... and {len(failing) - MAX_FAIL_ROWS} more in results.csv.</p>")
    else:
        parts.append("<p>None.</p>")
    # the test reads these after load: every figure decoded
    parts.append("<script>window.addEventListener('load',()=>{const im=[...document.images];"
                 "document.body.dataset.imagesTotal=im.length;"
                 "document.body.dataset.imagesLoaded=im.filter(i=>i.complete&&i.naturalWidth>0).length;});</script>")
    parts.append(f"<!-- {e(json.dumps({'samples': len(rows)}))} --></body></html>")
    d.write("report.html", "\n".join(parts).encode())


def text_summary(spec, rows):
    """The rates, the worst cases and the causes as Markdown (printed at the end of a sweep)."""
    out = ["| check | passed | rate | 95 % interval |", "|---|---|---|---|"]
    for name, k, m, lo, hi in check_rates(spec, rows):
        out.append(f"| {name} | {k} / {m} | {_pct(k, m)} | {_ci(lo, hi)} |")
    worst = worst_cases(spec, rows)
    if worst:
        out += ["", "| metric | worst | bound | sample | not computed (fails) |", "|---|---|---|---|---|"]
        for k, v, smp, missing in worst:
            b = spec["bounds"][k]
            out.append(f"| {k} | {v:.4g} | {b['op']} {b['value']:g} | {smp} | {missing} |")
    causes = failure_causes(rows)
    if causes:
        out += ["", "| cause | samples | share | of which the task was infeasible |", "|---|---|---|---|"]
        for c, k, inf in causes:
            out.append(f"| {c} | {k} | {100 * k / len(rows):.1f} % | {inf} |")
    return "\n".join(out)
