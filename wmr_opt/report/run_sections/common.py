"""What every section builder gets: the run's folder and the records of its stages."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wmr_opt.report.run_layout import read_result

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class RunView:
    """A finished (or partly finished) run, as the report reads it.

    Attributes
    ----------
    out : pathlib.Path
        The run's output folder; figures are linked relative to it.
    run : dict
        ``run.json`` (resolved spec, code version, times).
    """

    out: Path
    run: dict[str, Any]

    def record(self, stage: str) -> dict[str, Any] | None:
        """The stage's ``result.json`` record, or None when it has not finished.

        Parameters
        ----------
        stage : str
            The stage.

        Returns
        -------
        dict or None
        """
        return read_result(self.out, stage)

    def data(self, stage: str) -> dict[str, Any] | None:
        """The stage's data, or None when it has not finished or was skipped.

        Parameters
        ----------
        stage : str
            The stage.

        Returns
        -------
        dict or None
        """
        rec = self.record(stage)
        if rec is None or rec.get("status") == "skipped":
            return None
        return rec.get("data")

    def figure_dir(self, stage: str) -> Path:
        """Folder for figures the report draws for ``stage`` (``OUT/report_figures/stage``).

        Parameters
        ----------
        stage : str
            The stage.

        Returns
        -------
        pathlib.Path
            Created.
        """
        folder = self.out / "report_figures" / stage
        folder.mkdir(parents=True, exist_ok=True)
        return folder

    def rel(self, path: str | Path) -> str:
        """``path`` relative to OUT (how the page links it).

        Parameters
        ----------
        path : path
            A file inside OUT.

        Returns
        -------
        str
        """
        return Path(path).resolve().relative_to(self.out.resolve()).as_posix()


def missing_section(view: RunView, stage: str, title: str) -> dict[str, Any]:
    """A section for a stage that has not finished or was skipped, saying which.

    Parameters
    ----------
    view : RunView
        The run.
    stage : str
        The stage.
    title : str
        The section's title.

    Returns
    -------
    dict
    """
    rec = view.record(stage)
    why = "this stage has not run yet" if rec is None else \
        f"skipped: {rec.get('data', {}).get('skipped', 'no reason recorded')}"
    return {"title": title, "anchor": stage, "template": "run/missing.html", "why": why,
            "summary": [f"- {title}: {why}"]}


def table(headers: list[str], rows: list[list[object]]) -> dict[str, list]:
    """A table as the ``macros.table`` macro prints it.

    Parameters
    ----------
    headers : list of str
        Column titles (with units).
    rows : list of list
        Cell values (formatted by the ``fmt`` filter).

    Returns
    -------
    dict
    """
    return {"headers": headers, "rows": rows}
