"""The progress display of a study run: one rich bar per stage, on stderr."""

from __future__ import annotations

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)


def stage_progress(console: Console, show: bool) -> Progress:
    """Bars with the stage, points done of total, points per second, elapsed and left.

    Parameters
    ----------
    console : rich.console.Console
        Where the bars are drawn.
    show : bool
        False disables drawing (the object still accepts updates).
    """
    return Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                    MofNCompleteColumn(), TextColumn("{task.fields[rate]}"),
                    TimeElapsedColumn(), TimeRemainingColumn(), console=console,
                    disable=not show, transient=False)
