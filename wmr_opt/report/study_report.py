"""The report of a study: a static HTML page with figures, read from the store.

Nothing is recomputed: the page shows the resolved spec, the code version, the store's
status and the kind's analysis (:func:`wmr_opt.study.analysis.analyse`). The page is the
template ``templates/study.html`` (one included template per section), figures are PNGs
next to it (:mod:`wmr_opt.report.study_figures`).
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

from wmr_opt.config import dump_toml, write_text_atomic
from wmr_opt.report import study_figures
from wmr_opt.report.html import render
from wmr_opt.report.units import shown
from wmr_opt.sim.metrics import LOWER_BOUND_METRICS
from wmr_opt.study.montecarlo import concat_metrics
from wmr_opt.study.store import StudyStore

logger = logging.getLogger(__name__)

#: Gain points listed in the sweep table (passing points first, then by worst error).
SWEEP_ROWS = 40


def _table(headers: list[str], rows: list[list[object]]) -> dict[str, list]:
    return {"headers": headers, "rows": rows}


def _sweep_section(a: dict[str, Any], folder: Path) -> dict[str, Any]:
    pts = a["points"]
    section: dict[str, Any] = {"title": "Gain sweep over the vertices",
                               "template": "sweep.html", "figure": None}
    if not pts:
        return section
    order = sorted(range(len(pts)), key=lambda j: (not pts[j]["passed"],
                                                   pts[j]["worst"]["max_error_m"]))
    axes = list(a.get("axes", {}))
    rows = []
    for j in order[:SWEEP_ROWS]:
        p, w = pts[j], pts[j]["worst"]
        g = p["gains"]
        rows.append([p["conditions"][n] for n in axes]
                    + [g["gamma"], g["rho"], g["eta"], g["boundary_layer"],
                       g["wheel_torque_limit_Nm"], w["max_error_m"] * 1e3,
                       w["rms_error_m"] * 1e3, w["peak_wheel_torque_Nm"],
                       w["torque_variation_Nm_per_s"], w["t_settle_1mm_s"],
                       p["failed_vertices"], p["passed"], p["pareto"]])
    headers = [study_figures.axis_label(n, a["axes"][n]) for n in axes]
    table = _table(headers + [
        "gamma [1/s]", "rho [1/s]", "eta", "Phi [m/s, rad/s]", "limit [N m]",
        "worst max err [mm]", "worst RMS [mm]", "worst peak torque [N m]",
        "worst torque variation [N m/s]", "worst t_1mm [s]", "failing vertices", "pass",
        "Pareto" + (" (within its condition)" if axes else "")], rows)
    return {**section, "passed": a["passed"], "total": a["total"], "table": table,
            "conditions": bool(axes),
            "figure": study_figures.sweep_figure(pts, a["pareto"], folder)}


def _conditions_section(a: dict[str, Any], criteria: dict[str, float], folder: Path
                        ) -> dict[str, Any]:
    """Per scenario condition: the gain points meeting each criterion at every vertex."""
    c, pts, axes = a["conditions"], a["points"], list(a["axes"])
    rows = []
    for entry in c["table"]:
        best = pts[entry["best"]] if entry["best"] is not None else None
        rows.append([entry["conditions"][n] for n in axes]
                    + [f"{entry['criteria'][k]} / {entry['points']}" for k in criteria]
                    + [f"{entry['passed']} / {entry['points']}",
                       best["worst"]["max_error_m"] * 1e3 if best else math.nan,
                       study_figures.gains_label(best["gains"]) if best else ""])
    headers = ([study_figures.axis_label(n, a["axes"][n]) for n in axes]
               + [f"{k} <= {v:g} at every vertex" if k not in LOWER_BOUND_METRICS
                  else f"{k} >= {v:g} at every vertex" for k, v in criteria.items()]
               + ["every criterion", "best worst max err [mm]", "best gain point"])
    return {"title": "Scenario conditions", "template": "conditions.html",
            "table": _table(headers, rows), "robust": c["robust"],
            "robust_labels": [study_figures.gains_label(g) for g in c["robust"]],
            "gain_points": c["gain_points"], "conditions": len(c["table"]),
            "figures": study_figures.conditions_figures(a, folder) if pts else []}


def _mc_section(a: dict[str, Any], vertices: dict[str, Any] | None, folder: Path,
                results: list[dict[str, Any]], title: str,
                certification: dict[str, Any] | None = None) -> dict[str, Any]:
    section: dict[str, Any] = {"title": title, "template": "montecarlo.html", "mc": None,
                               "has_vertices": vertices is not None,
                               "certification": certification}
    if not a or not a["samples"]:
        return section
    worst_vertex = (vertices or {}).get("worst", {})
    rows = []
    for name, q in a["quantiles"].items():
        sh = shown(name)
        rows.append([sh.quantity, sh.unit,
                     *[sh.value(v) for v in (q["p50"], q["p90"], q["p95"], q["p99"],
                                             a["worst"][name],
                                             worst_vertex.get(name) if vertices else None)],
                     name])
    figure = study_figures.histogram_figure(concat_metrics(results), vertices, folder, title)
    worse = [{"key": w["metric"], "quantity": shown(w["metric"]).quantity,
              "unit": shown(w["metric"]).unit,
              "montecarlo": shown(w["metric"]).value(w["montecarlo"]),
              "vertices": shown(w["metric"]).value(w["vertices"])}
             for w in a.get("worse_than_vertices") or []]
    return {**section, "mc": a, "figure": figure, "worse_than_vertices": worse,
            "table": _table(["quantity", "unit", "p50", "p90", "p95", "p99", "worst sample",
                             "worst vertex", "key (SI)"], rows)}


def _search_section(s: dict[str, Any] | None, folder: Path) -> dict[str, Any]:
    section: dict[str, Any] = {"title": "Worst-case search", "template": "worstcase.html",
                               "search": None}
    if not s:
        return section
    try:
        sh = shown(s["metric"])
        section["worst"] = {"quantity": sh.quantity, "value": sh.value(s["value"]),
                            "unit": sh.unit}
    except KeyError:
        section["worst"] = {"quantity": s["metric"], "value": s["value"], "unit": ""}
    return {**section, "search": s, "figure": study_figures.search_figure(s, folder),
            "table": _table(["parameter", "worst-case value"],
                            [[k, v] for k, v in s["x"].items()])}


def _region_section(rows: list[dict[str, Any]], folder: Path) -> dict[str, Any]:
    section: dict[str, Any] = {"title": "Region of attraction and torque limits",
                               "template": "region.html", "figure": None}
    if not rows:
        return section
    table = _table(["offset [m]", "limit [N m]", "directions", "failed", "diverged",
                    "worst peak torque [N m]"],
                   [[r["offset_m"], r["torque_limit_Nm"], r["directions"], r["failed"],
                     r["diverged"], r["worst"]["peak_wheel_torque_Nm"]] for r in rows])
    return {**section, "table": table, "figure": study_figures.region_figure(rows, folder)}


def _shown_row(key: str, value: Any, objective: str | None) -> list[Any]:
    """A (quantity, unit, value, key) row in the pages' units (:mod:`~wmr_opt.report.units`).

    ``objective`` and ``penalised`` are values of the objective metric; other keys that
    are not metrics are shown as they are.
    """
    metric = objective if key in ("objective", "penalised") else key
    try:
        sh = shown(metric) if metric is not None else None
    except KeyError:
        sh = None
    if sh is None or isinstance(value, bool) or not isinstance(value, (int, float)):
        return [key, "", value, key]
    what = sh.quantity if metric == key else f"{key}: {sh.quantity}"
    return [what, sh.unit, sh.value(value), key]


def _tune_section(a: dict[str, Any], folder: Path, tuned_path: Path | None,
                  objective: str | None) -> dict[str, Any]:
    ref = a.get("refine")
    section: dict[str, Any] = {"title": "Tuning", "template": "tune.html", "refine": None}
    if not ref:
        return section
    return {**section, "refine": ref,
            "figure": study_figures.tune_figure(ref["history"], objective, folder),
            "table": _table(["quantity", "unit", "value", "key (SI)"],
                            [_shown_row(k, v, objective) for k, v in ref["value"].items()]),
            "verify_vertices": a.get("verify_vertices"),
            "verify_montecarlo": a.get("verify_montecarlo"),
            "verification": a.get("verification"),
            "tuned_path": None if tuned_path is None else str(tuned_path)}


def _sections(out_dir: Path, analysis: dict[str, Any], store: StudyStore, spec: dict[str, Any],
              folder: Path) -> list[dict[str, Any]]:
    """The page's sections for the study's kind, in order; each draws its figures."""
    kind = analysis["kind"]
    sections = []
    if kind in ("sweep", "tune"):
        sections.append(_sweep_section(analysis["sweep"], folder))
        if analysis["sweep"].get("axes"):
            sections.append(_conditions_section(analysis["sweep"], spec.get("criteria", {}),
                                                folder))
    if kind in ("montecarlo", "worstcase"):
        results = [r.result for r in store.points(stage="mc") if r.status == "done"]
        cert = analysis.get("certification")
        sections.append(_mc_section(analysis["montecarlo"], analysis.get("vertices"), folder,
                                    results, "Certification" if cert else "Monte Carlo",
                                    cert))
    if kind == "worstcase":
        sections.append(_search_section(analysis.get("search"), folder))
    if kind == "region":
        sections.append(_region_section(analysis["region"], folder))
    if kind == "tune":
        tuned = analysis.get("tuned_file")
        sections.append(_tune_section(analysis, folder, Path(tuned) if tuned else None,
                                      spec.get("tune", {}).get("objective")))
    return sections


def write_report(out_dir: str | Path, analysis: dict[str, Any],
                 store: StudyStore) -> Path:
    """Write ``OUT/report/index.html`` and its figures; returns the page's path.

    Parameters
    ----------
    out_dir : path
        The study's output folder; the page goes to its ``report/`` subfolder.
    analysis : dict
        The kind's analysis (:func:`wmr_opt.study.analysis.analyse`), with ``kind`` and
        ``status``.
    store : StudyStore
        The open store (resolved spec, metadata and the Monte Carlo results).

    Returns
    -------
    pathlib.Path
        Path of ``index.html``.
    """
    out = Path(out_dir)
    folder = out / "report"
    folder.mkdir(parents=True, exist_ok=True)
    spec = store.spec()
    meta = store.meta()
    study = spec.get("study", {})
    page = render("study.html", name=study.get("name", "study"), kind=analysis["kind"],
                  description=study.get("description", ""),
                  code_version=meta.get("code_version", "?"),
                  spec_hash=meta.get("spec_hash", "?")[:16], status=analysis["status"],
                  sections=_sections(out, analysis, store, spec, folder),
                  spec_toml=dump_toml(spec))
    path = folder / "index.html"
    write_text_atomic(path, page)
    logger.info("report written to %s", path)
    return path
