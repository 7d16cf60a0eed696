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
from pathlib import Path
from typing import Any

from wmr_opt.report import study_report
from wmr_opt.report.run_sections.common import RunView, missing_section
from wmr_opt.study import analysis as study_analysis
from wmr_opt.study.runner import require_store

logger = logging.getLogger(__name__)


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


def _builder_sections(view: RunView, stage: str) -> list[dict[str, Any]] | None:
    """The study report's sections of a stage, figures drawn into the report's folder."""
    got = study_analysis_of(view, stage)
    if got is None:
        return None
    analysis, spec, study_dir = got
    folder = view.figure_dir(stage)
    with require_store(study_dir) as store:
        sections = study_report._sections(study_dir, analysis, store, spec, folder)  # noqa: SLF001
    return [_prefixed(s, view.rel(folder)) for s in sections]


def _group(view: RunView, stage: str, title: str, intro: str,
           summary: list[str]) -> dict[str, Any]:
    subs = _builder_sections(view, stage)
    if subs is None:
        return missing_section(view, stage, title)
    data = view.data(stage) or {}
    return {"title": title, "anchor": stage, "template": "run/study_group.html",
            "intro": intro, "subsections": subs, "study_report": data.get("report"),
            "spec_file": data.get("spec_file"), "summary": summary}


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
    summary = []
    if got is not None:
        sw = got[0]["sweep"]
        summary = [f"- {sw['passed']} of {sw['total']} gain points pass every criterion at "
                   f"every vertex"]
    return _group(view, "sweep", "Gain sweep", "Every gain point of the grid is simulated "
                  "at every vertex of the uncertainty box; a point passes when every vertex "
                  "meets every criterion.", summary)


def montecarlo_section(view: RunView) -> dict[str, Any]:
    """Monte Carlo over the box and the worst-case search.

    Parameters
    ----------
    view : RunView
        The run.

    Returns
    -------
    dict
    """
    section = _group(view, "montecarlo", "Monte Carlo", "Plants and disturbances drawn "
                     "uniformly from the box.", [])
    search = _builder_sections(view, "worstcase")
    if section.get("subsections") is not None and search is not None:
        section["subsections"] = section["subsections"] + search
    got = study_analysis_of(view, "montecarlo")
    if got is not None:
        mc = got[0]["montecarlo"]
        section["summary"] = [f"- {mc['samples']} samples, {mc['failures']} failures; "
                              f"95 % upper bound on P_fail {mc['failure_upper_95']:.3g}"]
    return section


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
    return _group(view, "camera_sweep", "The camera loop", "The paper's gains with the "
                  "camera in the loop: frame rate, latency and estimator.", [])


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
    if data and data.get("tuned"):
        section["tuned_text"] = (view.out / data["tuned"]).read_text()
        section["summary"] = [f"- tuned config `{data['tuned']}` (verified)"]
    elif data:
        section["tuned_text"] = None
        section["summary"] = ["- no verified tuned config (candidate only)"]
    return section
