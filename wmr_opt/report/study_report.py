"""The report of a study: a static HTML page with figures, read from the store.

Nothing is recomputed: the page shows the resolved spec, the code version, the store's
status and the kind's analysis (:func:`wmr_opt.study.plan.analyse`).
"""

from __future__ import annotations

import html
import json
import logging
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from wmr_opt.config import dump_toml, write_text_atomic  # noqa: E402
from wmr_opt.study.montecarlo import concat_metrics  # noqa: E402
from wmr_opt.study.store import StudyStore  # noqa: E402

logger = logging.getLogger(__name__)


def _fmt(v: object) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if math.isnan(v):
            return "–"
        if math.isinf(v):
            return "∞" if v > 0 else "-∞"
        return f"{v:.4g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return html.escape(str(v))


def _table(headers: list[str], rows: list[list[object]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{_fmt(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _save(fig: plt.Figure, folder: Path, name: str) -> str:
    fig.tight_layout()
    fig.savefig(folder / name, dpi=110)
    plt.close(fig)
    return f'<img src="{name}" alt="{name}">'


def _sweep_section(a: dict[str, Any], folder: Path) -> str:
    pts = a["points"]
    if not pts:
        return "<p>No finished gain points.</p>"
    err = np.array([p["worst"]["max_error_m"] for p in pts]) * 1e3
    peak = np.array([p["worst"]["peak_wheel_torque_Nm"] for p in pts])
    chat = np.array([p["worst"]["torque_variation_Nm_per_s"] for p in pts])
    passed = np.array([p["passed"] for p in pts])
    front = np.array(a["pareto"], dtype=int)
    fig, ax = plt.subplots(figsize=(7, 5))
    finite = np.isfinite(err) & np.isfinite(peak)
    sc = ax.scatter(peak[finite], err[finite], c=np.log10(np.maximum(chat[finite], 1e-3)),
                    cmap="viridis", marker="o", s=28)
    if passed.any():
        ax.scatter(peak[passed & finite], err[passed & finite], facecolors="none",
                   edgecolors="k", s=80, label="passes all criteria")
    if front.size:
        ax.scatter(peak[front], err[front], marker="x", c="r", s=60, label="Pareto front")
    ax.set_xlabel("worst-case peak wheel torque [N m]")
    ax.set_ylabel("worst-case max position error after rms_after_s [mm]")
    ax.set_yscale("log")
    ax.set_xscale("log")
    ax.set_title("Gain points: accuracy vs torque (colour: log10 torque variation [N m/s])")
    fig.colorbar(sc, ax=ax, label="log10 worst torque variation [N m/s]")
    ax.legend(loc="best")
    img = _save(fig, folder, "sweep_pareto.png")
    order = sorted(range(len(pts)), key=lambda j: (not pts[j]["passed"],
                                                   pts[j]["worst"]["max_error_m"]))
    rows = []
    for j in order[:40]:
        p = pts[j]
        g = p["gains"]
        rows.append([g["gamma"], g["rho"], g["eta"], g["boundary_layer"],
                     g["wheel_torque_limit_Nm"], p["worst"]["max_error_m"] * 1e3,
                     p["worst"]["rms_error_m"] * 1e3, p["worst"]["peak_wheel_torque_Nm"],
                     p["worst"]["torque_variation_Nm_per_s"], p["worst"]["t_settle_1mm_s"],
                     p["failed_vertices"], p["passed"], p["pareto"]])
    table = _table(["gamma [1/s]", "rho [1/s]", "eta", "Phi [m/s, rad/s]", "limit [N m]",
                    "worst max err [mm]", "worst RMS [mm]", "worst peak torque [N m]",
                    "worst torque variation [N m/s]", "worst t_1mm [s]",
                    "failing vertices", "pass", "Pareto"], rows)
    return (f"<p>{a['passed']} of {a['total']} gain points pass every criterion at every "
            f"vertex. Best 40 shown, passing points first.</p>{img}{table}")


def _mc_section(a: dict[str, Any], vertices: dict[str, Any] | None, folder: Path,
                results: list[dict[str, Any]], title: str) -> str:
    if not a or not a["samples"]:
        return "<p>No Monte Carlo samples finished.</p>"
    parts = [f"<p>{a['samples']} samples, <b>{a['failures']} failures</b> "
             f"(rate {a['failure_rate']:.4g}); Clopper–Pearson 95 % upper bound on the "
             f"failure probability: <b>{a['failure_upper_95']:.4g}</b>; two-sided 95 % "
             f"interval [{a['failure_interval_95'][0]:.4g}, {a['failure_interval_95'][1]:.4g}]."
             f" Diverged: {a['diverged']}.</p>"]
    if a.get("worse_than_vertices"):
        items = "".join(f"<li>{html.escape(w['metric'])}: Monte Carlo {_fmt(w['montecarlo'])}"
                        f" vs vertices {_fmt(w['vertices'])}</li>"
                        for w in a["worse_than_vertices"])
        parts.append("<p><b>Monte Carlo found points worse than every vertex</b> — the "
                     "vertices alone do not bound these metrics (interior worst cases):"
                     f"</p><ul>{items}</ul>")
    elif vertices is not None:
        parts.append("<p>No sampled point is worse than the worst vertex on any metric.</p>")
    rows = [[name, q["p50"], q["p90"], q["p95"], q["p99"], a["worst"][name],
             (vertices or {}).get("worst", {}).get(name, math.nan) if vertices else math.nan]
            for name, q in a["quantiles"].items()]
    parts.append(_table(["metric", "p50", "p90", "p95", "p99", "worst sample",
                         "worst vertex"], rows))
    m = concat_metrics(results)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, name, scale, label in ((axes[0], "max_error_m", 1e3, "max position error [mm]"),
                                   (axes[1], "peak_wheel_torque_Nm", 1.0,
                                    "peak wheel torque [N m]")):
        v = np.asarray(m[name], dtype=float) * scale
        v = v[np.isfinite(v)]
        ax.hist(v, bins=40, color="tab:blue", alpha=0.8)
        if vertices is not None:
            ax.axvline(vertices["worst"][name] * scale, color="r", ls="--",
                       label="worst vertex")
            ax.legend()
        ax.set_xlabel(label)
        ax.set_ylabel("samples")
        ax.set_title(f"{title}: {name}")
    parts.append(_save(fig, folder, f"{title.replace(' ', '_')}_histograms.png"))
    return "".join(parts)


def _search_section(s: dict[str, Any] | None, folder: Path) -> str:
    if not s:
        return "<p>The search has not finished.</p>"
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(np.arange(1, len(s["history"]) + 1), s["history"], "o-")
    for v, lab in zip(s["start_values"], ("worst vertex", "worst Monte Carlo sample"),
                      strict=False):
        ax.axhline(v, ls="--", lw=1, label=lab, color="r" if "vertex" in lab else "g")
    ax.set_xlabel("generation")
    ax.set_ylabel(f"best {s['metric']}")
    ax.set_title("Worst-case search (differential evolution)")
    ax.legend()
    img = _save(fig, folder, "worstcase_history.png")
    rows = [[k, v] for k, v in s["x"].items()]
    return (f"<p>Worst <b>{html.escape(s['metric'])} = {_fmt(s['value'])}</b> after "
            f"{s['evaluations']} simulations ({s['generations']} generations); starts: "
            f"{_fmt(s['start_values'])}; improved on them: {_fmt(s['improved'])}.</p>"
            f"{_table(['parameter', 'worst-case value'], rows)}{img}")


def _region_section(rows: list[dict[str, Any]], folder: Path) -> str:
    if not rows:
        return "<p>No finished points.</p>"
    offsets = sorted({r["offset_m"] for r in rows})
    limits = sorted({r["torque_limit_Nm"] for r in rows})
    grid = np.full((len(limits), len(offsets)), np.nan)
    for r in rows:
        grid[limits.index(r["torque_limit_Nm"]), offsets.index(r["offset_m"])] = \
            r["failed"] / r["directions"]
    fig, ax = plt.subplots(figsize=(7, 3.8))
    im = ax.imshow(grid, origin="lower", aspect="auto", cmap="Reds", vmin=0, vmax=1)
    ax.set_xticks(range(len(offsets)), [f"{o:g}" for o in offsets])
    ax.set_yticks(range(len(limits)), [("none" if v == 0 else f"{v:g}") for v in limits])
    ax.set_xlabel("initial offset from the reference start [m]")
    ax.set_ylabel("wheel-torque limit [N m]")
    ax.set_title("Fraction of initial directions that fail")
    fig.colorbar(im, ax=ax, label="failed fraction")
    img = _save(fig, folder, "region_failures.png")
    table = _table(["offset [m]", "limit [N m]", "directions", "failed", "diverged",
                    "worst peak torque [N m]"],
                   [[r["offset_m"], r["torque_limit_Nm"], r["directions"], r["failed"],
                     r["diverged"], r["worst"]["peak_wheel_torque_Nm"]] for r in rows])
    return img + table


def _tune_section(a: dict[str, Any], folder: Path, tuned_path: Path | None) -> str:
    ref = a.get("refine")
    if not ref:
        return "<p>The refinement has not finished.</p>"
    fig, ax = plt.subplots(figsize=(7, 3.5))
    h = np.array(ref["history"], dtype=float)
    ax.plot(np.arange(1, h.size + 1), h, ".", label="evaluation")
    ax.plot(np.arange(1, h.size + 1), np.minimum.accumulate(h), "-", label="best so far")
    ax.set_yscale("log")
    ax.set_xlabel("evaluation")
    ax.set_ylabel("penalised objective")
    ax.set_title("Nelder–Mead refinement from the best grid point")
    ax.legend()
    img = _save(fig, folder, "tune_history.png")
    parts = [f"<p>Start (best grid point): {_fmt(json.dumps(ref['start']))}, objective "
             f"{_fmt(ref['start_value'])}.<br>Tuned: {_fmt(json.dumps(ref['best']))}.</p>",
             _table(["quantity", "value"], [[k, v] for k, v in ref["value"].items()]), img]
    vv = a.get("verify_vertices")
    if vv:
        parts.append(f"<p>Verification on the vertices: {vv['failed_samples']} of "
                     f"{vv['samples']} fail the criteria; pass: {_fmt(vv['passed'])}.</p>")
    if a.get("verify_montecarlo"):
        m = a["verify_montecarlo"]
        parts.append(f"<p>Monte Carlo verification: {m['failures']} failures in "
                     f"{m['samples']} samples; 95 % upper bound {m['failure_upper_95']:.4g}."
                     "</p>")
    if tuned_path is not None:
        parts.append(f"<p>Tuned controller config: <code>{html.escape(str(tuned_path))}"
                     "</code></p>")
    return "".join(parts)


def write_report(out_dir: str | Path, analysis: dict[str, Any],
                 store: StudyStore) -> Path:
    """Write ``OUT/report/index.html`` and its figures; returns the page's path."""
    folder = Path(out_dir) / "report"
    folder.mkdir(parents=True, exist_ok=True)
    spec = store.spec()
    meta = store.meta()
    kind = analysis["kind"]
    name = spec.get("study", {}).get("name", "study")
    body = [f"<h1>Study {html.escape(name)} ({kind})</h1>",
            f"<p>{html.escape(spec.get('study', {}).get('description', ''))}</p>",
            f"<p>Code version {html.escape(meta.get('code_version', '?'))}; spec hash "
            f"{html.escape(meta.get('spec_hash', '?')[:16])}; points: "
            f"{_fmt(json.dumps(analysis['status']))}.</p>"]
    if kind in ("sweep", "tune"):
        body += ["<h2>Gain sweep over the vertices</h2>",
                 _sweep_section(analysis["sweep"], folder)]
    if kind in ("montecarlo", "worstcase"):
        results = [r.result for r in store.points(stage="mc") if r.status == "done"]
        body += ["<h2>Monte Carlo</h2>",
                 _mc_section(analysis["montecarlo"], analysis.get("vertices"), folder, results,
                             "Monte Carlo")]
    if kind == "worstcase":
        body += ["<h2>Worst-case search</h2>", _search_section(analysis.get("search"), folder)]
    if kind == "region":
        body += ["<h2>Region of attraction and torque limits</h2>",
                 _region_section(analysis["region"], folder)]
    if kind == "tune":
        tuned = Path(out_dir) / "tuned.toml"
        body += ["<h2>Tuning</h2>", _tune_section(analysis, folder,
                                                  tuned if tuned.exists() else None)]
    body += ["<h2>Resolved spec</h2>", f"<pre>{html.escape(dump_toml(spec))}</pre>"]
    page = ("<!DOCTYPE html><html><head><meta charset='utf-8'>"
            f"<title>wmr_opt study {html.escape(name)}</title><style>"
            "body{font-family:sans-serif;max-width:1100px;margin:2em auto;}"
            "table{border-collapse:collapse;font-size:0.85em;margin:1em 0;}"
            "td,th{border:1px solid #bbb;padding:3px 6px;text-align:right;}"
            "img{max-width:100%;} pre{background:#f5f5f5;padding:1em;font-size:0.8em;}"
            "</style></head><body>" + "".join(body) + "</body></html>")
    path = folder / "index.html"
    write_text_atomic(path, page)
    logger.info("report written to %s", path)
    return path
