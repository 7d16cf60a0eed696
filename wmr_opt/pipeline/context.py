"""What a stage gets to work with: its settings, its folder and the earlier stages' data."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from wmr_opt.errors import WmrOptError
from wmr_opt.pipeline.spec import RunSpec

logger = logging.getLogger(__name__)


class StageSkippedError(WmrOptError):
    """A stage that cannot run for a reason the report should show (not an error).

    Raised by a stage's ``run`` when an input it needs is missing for a legitimate reason
    (e.g. deployment when tuning found no verified config); the runner records the reason
    and goes on.
    """


@dataclass
class StageContext:
    """One stage's inputs.

    Attributes
    ----------
    spec : RunSpec
        The resolved run spec.
    stage : str
        This stage's name.
    settings : dict
        This stage's settings (:data:`wmr_opt.pipeline.spec.STAGE_KEYS`), scale merged.
    out : pathlib.Path
        The run's output folder.
    folder : pathlib.Path
        This stage's folder ``OUT/<stage>`` (created).
    results : dict
        Stage name -> ``data`` of every stage finished before this one.
    workers : int or None
        Worker processes for the study stages (None: one per core).
    scheduler : str or None
        Address of a Dask scheduler the study stages run on (``tcp://HOST:PORT``).
    dask_local : int or None
        Start a local Dask cluster of this many workers on 127.0.0.1 for each study.
    show_progress : bool
        Draw progress bars for long work.
    echo : callable
        Prints one progress line for the user.
    """

    spec: RunSpec
    stage: str
    settings: dict[str, Any]
    out: Path
    folder: Path
    results: dict[str, dict[str, Any]] = field(default_factory=dict)
    workers: int | None = None
    show_progress: bool = True
    echo: Callable[[str], None] = logger.info
    scheduler: str | None = None
    dask_local: int | None = None

    def rel(self, path: str | Path) -> str:
        """``path`` relative to OUT, as the report links it.

        Parameters
        ----------
        path : path
            A file inside OUT.

        Returns
        -------
        str
            POSIX relative path.
        """
        return Path(path).resolve().relative_to(self.out.resolve()).as_posix()

    def say(self, text: str) -> None:
        """Print one progress line, prefixed with the stage's name.

        Parameters
        ----------
        text : str
            The message.
        """
        self.echo(f"  [{self.stage}] {text}")
