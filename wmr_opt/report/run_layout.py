"""The layout of a pipeline run's output folder, shared by the pipeline and its report.

``OUT/run.json`` holds the resolved run spec, the code version, the start time and the
run time; each stage writes ``OUT/<stage>/result.json`` (:func:`write_result`) when it
finishes, with its inputs' key, its run time and its data (numbers, and the paths of its
figures and files relative to OUT). The report reads only these files.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

from wmr_opt.config import json_ready, write_text_atomic

logger = logging.getLogger(__name__)

#: The stages in the order they run and appear in the report.
STAGES: tuple[str, ...] = ("plan", "simulate", "sweep", "montecarlo", "worstcase",
                           "camera_sweep", "tune", "vision", "deploy")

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
