"""The layout of a pipeline run's output folder, shared by the pipeline and its report.

``OUT/run.json`` holds the resolved run spec, the code version, the start time and the
run time; each stage writes ``OUT/<stage>/result.json`` (:func:`write_result`) when it
finishes, with its inputs' key, its run time and its data (numbers, and the paths of its
figures and files relative to OUT). The report reads only these files.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wmr_opt.config import json_ready, write_text_atomic

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class StageLayout:
    """What the report knows of one pipeline stage (the pipeline's registry extends it).

    Attributes
    ----------
    name : str
        The stage's name: its folder ``OUT/<name>``, its ``[run.<name>]`` table and its
        ``--only`` choice.
    title : str
        One line saying what the stage computes (``--only`` help, docs).
    section : str
        Anchor of the report section that shows the stage's data (a section of
        :data:`wmr_opt.report.run_report.SECTIONS`).
    template : str
        The section's template under ``templates/`` when the stage's data are there.
    """

    name: str
    title: str
    section: str
    template: str


#: The stages in the order they run: the one table of their names, titles and sections.
STAGE_LAYOUTS: tuple[StageLayout, ...] = (
    StageLayout("plan", "shortest path, smoothed, timed and tracked from rest to rest",
                "plan", "run/plan.html"),
    StageLayout("simulate", "the nominal run in the ideal and the camera loop", "simulate",
                "run/simulate.html"),
    StageLayout("sweep", "the gain sweep over the uncertainty box", "sweep",
                "run/study_group.html"),
    StageLayout("montecarlo", "Monte Carlo over the box and its error envelope",
                "montecarlo", "run/study_group.html"),
    StageLayout("worstcase", "the worst-case search inside the box", "montecarlo",
                "run/study_group.html"),
    StageLayout("camera_sweep", "the camera-loop sweep and its predicted stability border",
                "camera_sweep", "run/study_group.html"),
    StageLayout("tune", "gains tuned in the camera loop, then verified", "tune",
                "run/study_group.html"),
    StageLayout("vision", "camera calibration and localisation along the nominal run",
                "vision", "run/vision.html"),
    StageLayout("deploy", "firmware header, hardware-in-the-loop run and link check",
                "deploy", "run/deploy.html"),
)

#: The stages' names in the order they run (:data:`STAGE_LAYOUTS`).
STAGES: tuple[str, ...] = tuple(s.name for s in STAGE_LAYOUTS)

#: File names in OUT.
RUN_FILE = "run.json"
RESULT_FILE = "result.json"
PAGE_FILE = "index.html"
SUMMARY_FILE = "summary.md"


def stage_dir(out: str | Path, stage: str) -> Path:
    """The folder of one stage, ``OUT/<stage>`` (not created).

    Parameters
    ----------
    out : path
        The run's output folder.
    stage : str
        One of :data:`STAGES`.

    Returns
    -------
    pathlib.Path
    """
    if stage not in STAGES:
        raise ValueError(f"unknown stage {stage!r}; expected one of {', '.join(STAGES)}")
    return Path(out) / stage


def read_json(path: Path) -> dict[str, Any] | None:
    """A JSON object from a file, or None when the file does not exist.

    Parameters
    ----------
    path : pathlib.Path
        The file.

    Returns
    -------
    dict or None
    """
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        return None


def read_result(out: str | Path, stage: str) -> dict[str, Any] | None:
    """A finished stage's record (``key``, ``seconds``, ``finished_utc``, ``data``), or None.

    Parameters
    ----------
    out : path
        The run's output folder.
    stage : str
        One of :data:`STAGES`.

    Returns
    -------
    dict or None
        None when the stage has not finished.
    """
    return read_json(stage_dir(out, stage) / RESULT_FILE)


def write_result(out: str | Path, stage: str, record: dict[str, Any]) -> Path:
    """Write a finished stage's record atomically (NaN and inf become null).

    Parameters
    ----------
    out : path
        The run's output folder.
    stage : str
        One of :data:`STAGES`.
    record : dict
        ``key``, ``seconds``, ``finished_utc`` and ``data``.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    path = stage_dir(out, stage) / RESULT_FILE
    write_text_atomic(path, json.dumps(json_ready(record), indent=1))
    logger.debug("stage %s recorded in %s", stage, path)
    return path
