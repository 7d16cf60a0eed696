"""The study sections of the run's page, each read from its study's store in OUT.

They are the gain sweep, Monte Carlo with the worst-case search, the camera loop and the
tuning.

The sections reuse the study report's builders (:mod:`wmr_opt.report.study_report`), so a
study looks the same here and in its own report; figures go to
``OUT/report_figures/<stage>/`` and are linked relative to the page.
"""

from __future__ import annotations

import json
import logging
import math
import re
from pathlib import Path
from typing import Any

from wmr_opt.report import study_report
from wmr_opt.report.run_figures import gain_heatmaps_figure
from wmr_opt.report.run_sections.common import RunView, missing_section, table
from wmr_opt.report.study_figures import gains_label
from wmr_opt.sim.metrics import METRICS
from wmr_opt.study import analysis as study_analysis
from wmr_opt.study.runner import require_store

logger = logging.getLogger(__name__)

#: Metric name -> :class:`~wmr_opt.sim.metrics.Metric` (unit, description, direction).
METRICS_BY_NAME = {m.name: m for m in METRICS}


def _prefixed(section: dict[str, Any], prefix: str) -> dict[str, Any]:
    """The section with its figure names made relative to the page."""
    out = dict(section)
    if out.get("figure"):
        out["figure"] = f"{prefix}/{out['figure']}"
    if out.get("figures"):
        out["figures"] = [f"{prefix}/{f}" for f in out["figures"]]
    return out


def study_analysis_of(view: RunView, stage: str) -> tuple[dict[str, Any], dict[str, Any],
                                                          Path] | None:
    """The analysis of a finished study stage (from its store), its spec and folder.

    Parameters
    ----------
    view : RunView
        The run.
    stage : str
        A study stage.

    Returns
    -------
    tuple or None
        ``(analysis, spec, study_dir)``; None when the stage has not finished. The
        analysis of a tuning study carries the verification from its ``summary.json``.
    """
    data = view.data(stage)
    if data is None:
        return None
    study_dir = view.out / data["study_dir"]
    with require_store(study_dir) as store:
        spec = store.spec()
        analysis = study_analysis.analyse(spec, store)
        analysis["_results"] = [r.result for r in store.points(stage="mc")
                                if r.status == "done"]
    summary = json.loads((study_dir / "summary.json").read_text())
    for key in ("verification", "tuned_file", "tuned_hash"):
        if key in summary:
            analysis[key] = summary[key]
    return analysis, spec, study_dir


def _builder_sections(view: RunView, stage: str, label: str = ""
                      ) -> list[dict[str, Any]] | None:
    """The study report's sections of a stage, figures drawn into the report's folder."""
    got = study_analysis_of(view, stage)
    if got is None:
        return None
    analysis, spec, study_dir = got
    folder = view.figure_dir(stage)
    with require_store(study_dir) as store:
        sections = study_report._sections(study_dir, analysis, store, spec, folder)  # noqa: SLF001
    return [{**_prefixed(s, view.rel(folder)), "title": f"{label}{s['title']}"}
            for s in sections]


def _group(view: RunView, stage: str, title: str, intro: str,
           summary: list[str]) -> dict[str, Any]:
    subs = _builder_sections(view, stage)
    if subs is None:
        return missing_section(view, stage, title)
    data = view.data(stage) or {}
    return {"title": title, "anchor": stage, "template": "run/study_group.html",
            "intro": intro, "subsections": subs, "study_report": data.get("report"),
            "spec_file": data.get("spec_file"), "summary": summary}


def chosen_point(points: list[dict[str, Any]]) -> int | None:
    """The sweep's chosen point: the passing point with the smallest worst max error.

    Ties go to the smaller worst torque variation.

    Parameters
    ----------
    points : list of dict
        The sweep's points.

    Returns
    -------
    int or None
        None when no point passes.
    """
    passing = [k for k, p in enumerate(points) if p["passed"]]
    if not passing:
        return None
    return min(passing, key=lambda k: (points[k]["worst"]["max_error_m"],
                                       points[k]["worst"]["torque_variation_Nm_per_s"]))


def sweep_section(view: RunView) -> dict[str, Any]:
    """The gain sweep against the vertices of the uncertainty box.

    Parameters
    ----------
    view : RunView
        The run.

    Returns
    -------
    dict
    """
    got = study_analysis_of(view, "sweep")
    section = _group(view, "sweep", "Gain sweep", "Every gain point of the grid is "
                     "simulated at every vertex of the uncertainty box; a point passes when "
                     "every vertex meets every criterion.", [])
    if got is None:
        return section
    sw = got[0]["sweep"]
    pts = sw["points"]
    k = chosen_point(pts)
    fig = gain_heatmaps_figure(pts, sw["pareto"], k, view.figure_dir("sweep"))
    section["heatmap"] = None if fig is None else view.rel(fig)
    section["chosen"] = None if k is None else {
        "gains": gains_label(pts[k]["gains"]),
        "max_error_mm": 1e3 * pts[k]["worst"]["max_error_m"],
        "peak_torque_Nm": pts[k]["worst"]["peak_wheel_torque_Nm"],
        "torque_variation_Nm_per_s": pts[k]["worst"]["torque_variation_Nm_per_s"]}
    section["summary"] = [f"- {sw['passed']} of {sw['total']} gain points pass every "
                          f"criterion at every vertex"]
    if k is not None:
        c = section["chosen"]
        section["summary"].append(f"- chosen: {c['gains']}, worst max error "
                                  f"{c['max_error_mm']:.3g} mm, worst peak torque "
                                  f"{c['peak_torque_Nm']:.3g} N m")
    return section


def _search_vs_vertex(view: RunView) -> dict[str, Any] | None:
    """The worst point the search found against the worst vertex and Monte Carlo sample."""
    got = study_analysis_of(view, "worstcase")
    if got is None or not got[0].get("search"):
        return None
    a = got[0]
    s = a["search"]
    metric = s["metric"]
    vert = (a.get("vertices") or {}).get("worst", {}).get(metric)
    mc = (a.get("montecarlo") or {}).get("worst", {}).get(metric)
    rows = [["worst vertex", vert], ["worst Monte Carlo sample", mc],
            ["worst point found by the search", s["value"]]]
    ratio = s["value"] / vert if vert not in (None, 0) else None
    return {"metric": metric, "table": table(["where", f"{metric}"], rows),
            "ratio_to_vertex": ratio, "x": s["x"], "evaluations": s["evaluations"]}


def search_sentence(sv: dict[str, Any]) -> str:
    """The worst-case search against the worst vertex, as a sentence.

    Parameters
    ----------
    sv : dict
        ``metric``, ``table`` (rows: worst vertex, worst sample, search), ``evaluations``.

    Returns
    -------
    str
        E.g. "56 simulations inside the box found at worst a total variation of the wheel
        torques per second of 8308 N m/s, equal to the worst vertex's (8308 N m/s): the
        vertices bound it".
    """
    metric = METRICS_BY_NAME[sv["metric"]]
    vertex, _, found = (row[1] for row in sv["table"]["rows"])
    what = re.sub(r"\s*\[[^\]]*\]", "", metric.description).strip()
    unit = "" if metric.unit in ("", "1") else f" {metric.unit}"
    worse = found < vertex if metric.larger_is_better else found > vertex
    gap = abs(found - vertex) / abs(vertex) if vertex else math.inf
    if gap < 1e-3:
        how, verdict = "equal to", "the vertices bound it"
    elif worse:
        how, verdict = f"{100 * gap:.3g} % worse than", "the vertices do not bound it"
    else:
        how, verdict = f"{100 * gap:.3g} % better than", "the vertices bound it"
    return (f"{sv['evaluations']} simulations inside the box found at worst a {what} of "
            f"{found:.4g}{unit}, {how} the worst vertex's ({vertex:.4g}{unit}): {verdict}")


def montecarlo_section(view: RunView) -> dict[str, Any]:
    """Monte Carlo over the box, its error envelope over time, and the worst-case search.

    Parameters
    ----------
    view : RunView
        The run.

    Returns
    -------
    dict
    """
    section = _group(view, "montecarlo", "Monte Carlo and the worst case", "Plants and "
                     "disturbances drawn uniformly from the box.", [])
    search = _builder_sections(view, "worstcase", "Worst-case study: ")
    if section.get("subsections") is not None and search is not None:
        section["subsections"] = section["subsections"] + search
    data = view.data("montecarlo") or {}
    section["envelope"] = data.get("envelope")
    section["search_vs_vertex"] = _search_vs_vertex(view)
    got = study_analysis_of(view, "montecarlo")
    if got is not None:
        mc = got[0]["montecarlo"]
        section["summary"] = [f"- {mc['samples']} samples, {mc['failures']} failures; "
                              f"95 % upper bound on P_fail {mc['failure_upper_95']:.3g}"]
    sv = section["search_vs_vertex"]
    if sv is not None and sv["ratio_to_vertex"] is not None:
        sv["sentence"] = search_sentence(sv)
        section["summary"].append(f"- worst-case search: {sv['sentence']}")
    return section


def _border_table(borders: list[dict[str, Any]]) -> dict[str, list]:
    """Per boundary layer and rate: the predicted largest stable latency [ms]."""
    rows = []
    for b in borders:
        for rate, lat in zip(b["rates_hz"], b["border_latency_s"], strict=True):
            text = (f"> {1e3 * b['latency_s'][-1]:g}" if lat is None or lat != lat
                    else "unstable at 0" if lat == 0 else f"{1e3 * lat:.1f}")
            rows.append([f"({b['boundary_layer'][0]:g}, {b['boundary_layer'][1]:g})", rate,
                         text])
    return table(["boundary layer Phi [m/s, rad/s]", "camera rate [Hz]",
                  "predicted largest stable latency [ms]"], rows)


def camera_section(view: RunView) -> dict[str, Any]:
    """The paper's gains in the camera loop over rate, latency and estimator.

    Parameters
    ----------
    view : RunView
        The run.

    Returns
    -------
    dict
    """
    section = _group(view, "camera_sweep", "The camera loop", "The paper's gains with the "
                     "camera in the loop: frame rate, latency and estimator, each at every "
                     "vertex of the box.", [])
    data = view.data("camera_sweep")
    if data is None:
        return section
    section["map_figure"] = data.get("map_figure")
    section["border_table"] = _border_table(data.get("border", []))
    got = study_analysis_of(view, "camera_sweep")
    pts = got[0]["sweep"]["points"] if got else []
    keep = {"1 mm": 1e-3, "1 cm": 1e-2}
    summary = []
    for label, bound in keep.items():
        ok = [p for p in pts if p["worst"].get("max_error_m") is not None
              and p["worst"]["max_error_m"] <= bound]
        summary.append(f"- {len(ok)} of {len(pts)} (rate, latency, estimator, layer) "
                       f"conditions keep {label} at every vertex")
    section["summary"] = summary
    return section


def tune_section(view: RunView) -> dict[str, Any]:
    """Tuning under the camera loop and the wheel limit, and its verification.

    Parameters
    ----------
    view : RunView
        The run.

    Returns
    -------
    dict
    """
    section = _group(view, "tune", "Tuned controller", "Gains tuned in the camera loop "
                     "within the wheel-torque limit, then verified.", [])
    data = view.data("tune")
    got = study_analysis_of(view, "tune")
    if got is not None and got[0].get("refine") and got[0].get("verification"):
        best, ver = got[0]["refine"]["best"], got[0]["verification"]
        vv, mc = ver.get("vertices", {}), ver.get("montecarlo", {})
        section["summary"] = [
            f"- tuned gains: {gains_label(best)}",
            f"- verification {'passed' if ver['passed'] else 'FAILED'}: worst max error "
            f"{1e3 * vv.get('worst_max_error_m', float('nan')):.3g} mm and peak torque "
            f"{vv.get('worst_peak_wheel_torque_Nm', float('nan')):.3g} N m at the "
            f"{vv.get('samples', 0)} vertices; {mc.get('failures', 0)} failures in "
            f"{mc.get('samples', 0)} samples, P_fail <= {mc.get('failure_upper', 1.0):.3g} "
            f"at {100 * mc.get('confidence', 0.95):g} %"]
    if data and data.get("tuned"):
        section["tuned_text"] = (view.out / data["tuned"]).read_text()
        section["summary"].append(f"- tuned config `{data['tuned']}` (verified; a copy is "
                                  f"`tuned.toml` beside this page)")
    elif data:
        section["tuned_text"] = None
        section["summary"].append("- no verified tuned config (candidate only)")
    return section
