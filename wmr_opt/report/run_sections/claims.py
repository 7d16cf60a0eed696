"""The paper's claims beside what this run measured (being built: see issue 13)."""

from __future__ import annotations

from typing import Any

from wmr_opt.report.run_sections.common import RunView, missing_section

TITLE = "The paper's claims beside ours"


def section(view: RunView) -> dict[str, Any]:
    """The claims table.

    Parameters
    ----------
    view : RunView
        The run.

    Returns
    -------
    dict
    """
    return missing_section(view, "simulate", TITLE)
