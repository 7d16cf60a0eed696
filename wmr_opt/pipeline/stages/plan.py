"""Stage plan of the pipeline (being built: see issue 13)."""

from __future__ import annotations

from typing import Any

from wmr_opt.pipeline.context import StageContext, StageSkippedError


def run(ctx: StageContext) -> dict[str, Any]:
    """Not built yet: recorded as skipped with the reason.

    Parameters
    ----------
    ctx : StageContext
        The stage.

    Returns
    -------
    dict
    """
    raise StageSkippedError("stage plan is not built yet")
