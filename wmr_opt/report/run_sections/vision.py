"""Section of stage vision on the run's page (being built: see issue 13)."""

from __future__ import annotations

from typing import Any

from wmr_opt.report.run_sections.common import RunView, missing_section

TITLE = "vision"


def section(view: RunView) -> dict[str, Any]:
    """The section of stage vision.

    Parameters
    ----------
    view : RunView
        The run.

    Returns
    -------
    dict
    """
    return missing_section(view, "vision", TITLE)
