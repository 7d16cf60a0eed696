"""The page of a pipeline run: ``OUT/index.html`` and ``OUT/summary.md``.

Written by ``wmr-opt run`` and ``wmr-opt report OUT`` from what OUT holds, never
recomputed.

Each stage's section comes from its module in :mod:`wmr_opt.report.run_sections`; the
page is the template ``templates/run/page.html`` (Jinja2, autoescaped, inline CSS), its
figures are PNG files inside OUT, linked by relative paths, so the folder can be zipped
and sent.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

from wmr_opt.config import dump_toml, load_toml, write_text_atomic
from wmr_opt.errors import StudyError
from wmr_opt.report.html import render
from wmr_opt.report.run_layout import PAGE_FILE, RUN_FILE, SUMMARY_FILE, read_json
from wmr_opt.report.run_sections import claims, deploy, plan, simulate, studies, vision
from wmr_opt.report.run_sections.common import RunView
from wmr_opt.report.run_verdict import RunVerdict, run_verdict

logger = logging.getLogger(__name__)

#: The page's sections in order: (anchor, builder taking the run's view). Every stage of
#: :data:`~wmr_opt.report.run_layout.STAGE_LAYOUTS` names the anchor of the section that
#: shows it (a test checks both ways); ``claims`` reads the simulate and vision stages.
SECTIONS: tuple[tuple[str, Callable[[RunView], dict[str, Any]]], ...] = (
    ("plan", plan.section), ("simulate", simulate.section), ("claims", claims.section),
    ("sweep", studies.sweep_section), ("montecarlo", studies.montecarlo_section),
    ("camera_sweep", studies.camera_section), ("vision", vision.section),
    ("tune", studies.tune_section), ("deploy", deploy.section))


def _spec_text(run: dict[str, Any]) -> str:
    """The scenario file's text as TOML (resolved spec for the page's last section)."""
    path = Path(run["spec"]["scenario"])
    try:
        return dump_toml(load_toml(path, "scenario file"), header=f"{path}")
    except Exception as err:  # noqa: BLE001 - the page still renders without it
        return f"(the scenario file {path} cannot be read: {err})"


def timing_text(run: dict[str, Any]) -> str:
    """How long the last ``wmr-opt run`` took, and which stages it computed or reused.

    Parameters
    ----------
    run : dict
        ``run.json``.

    Returns
    -------
    str
        E.g. ``"this run took 0.0434 s: 0 stages computed in 0 s, 9 cached from an
        earlier run (computed then in 80.1 s)"``.
    """
    statuses = [v.get("status") for v in run.get("stages", {}).values()]
    ran, cached = statuses.count("ran"), statuses.count("cached")
    skipped, not_run = statuses.count("skipped"), statuses.count("not run")
    seconds = run.get("seconds")
    took = f"{seconds:.3g} s" if isinstance(seconds, (int, float)) else "an unrecorded time"
    parts = [f"{ran} stage{'s' if ran != 1 else ''} computed in "
             f"{run.get('compute_seconds', 0.0):.3g} s"]
    if cached:
        earlier = run.get("cached_seconds")
        parts.append(f"{cached} cached from an earlier run" +
                     (f" (computed then in {earlier:.3g} s)"
                      if isinstance(earlier, (int, float)) else ""))
    if skipped:
        parts.append(f"{skipped} skipped")
    if not_run:
        parts.append(f"{not_run} not run (--only)")
    return f"this run took {took}: " + ", ".join(parts)


def _summary_md(run: dict[str, Any], sections: list[dict[str, Any]],
                verdict: RunVerdict) -> str:
    """``summary.md``: the verdict, then the key numbers of every section."""
    lines = [f"# wmr_opt run {run['spec']['name']}", "",
             f"**Verdict: {verdict.headline}**", "",
             *[f"- {c.line}" for c in verdict.checks], *([""] if verdict.checks else []),
             f"- spec: `{run['spec']['spec']}` (scale {run['spec']['scale']})",
             f"- code version {run['code_version']}, started {run['started_utc']}; "
             f"{timing_text(run)}", ""]
    for s in sections:
        lines += [f"## {s['title']}", "", *s.get("summary", []), ""]
    return "\n".join(lines)


def write_run_report(out: str | Path) -> Path:
    """Write ``OUT/index.html`` and ``OUT/summary.md`` from what OUT holds.

    Parameters
    ----------
    out : path
        A pipeline run's output folder (with ``run.json``).

    Returns
    -------
    pathlib.Path
        The page's path.

    Raises
    ------
    StudyError
        When OUT holds no run (no ``run.json``).
    """
    out = Path(out)
    run = read_json(out / RUN_FILE)
    if run is None:
        raise StudyError(f"{out}: no {RUN_FILE}; expected the folder of 'wmr-opt run'")
    view = RunView(out, run)
    sections = [build(view) for _anchor, build in SECTIONS]
    stages = [{"stage": k, **v} for k, v in run.get("stages", {}).items()]
    verdict = run_verdict(out)
    page = render("run/page.html", run=run, sections=sections, stages=stages,
                  spec_text=_spec_text(run), verdict=verdict, timing=timing_text(run))
    path = out / PAGE_FILE
    write_text_atomic(path, page)
    write_text_atomic(out / SUMMARY_FILE, _summary_md(run, sections, verdict))
    logger.info("run report written to %s", path)
    return path
