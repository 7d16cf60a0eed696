"""What a stage gets to work with: its settings, its folder and the inputs it declared.

A stage reads only what its :class:`~wmr_opt.pipeline.registry.StageDef` declares (those
inputs, and nothing else, make its cache key): ``ctx.results`` holds the data of the
stages in its ``depends_on`` and ``ctx.spec`` (the scenario file) is there when it
``reads_scenario``; reading anything else raises :class:`UndeclaredInputError`, so a
stage cannot silently depend on an input whose change would not re-run it.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from wmr_opt.errors import WmrOptError
from wmr_opt.pipeline.registry import SCENARIO, stage_def
from wmr_opt.pipeline.spec import RunSpec

logger = logging.getLogger(__name__)


class UndeclaredInputError(WmrOptError):
    """A stage read an input its registry entry does not declare (a bug in the stage)."""


class DeclaredResults(Mapping[str, dict[str, Any]]):
    """The data of the earlier stages one stage declared; any other name is an error.

    Parameters
    ----------
    stage : str
        The reading stage.
    declared : tuple of str
        Its ``depends_on``.
    results : mapping
        Stage name -> data of the stages finished so far.
    """

    def __init__(self, stage: str, declared: tuple[str, ...],
                 results: Mapping[str, dict[str, Any]]) -> None:
        self._stage = stage
        self._declared = declared
        self._results = {k: v for k, v in results.items() if k in declared}

    def _check(self, name: str) -> None:
        if name not in self._declared:
            raise UndeclaredInputError(
                f"stage {self._stage!r} read the data of stage {name!r}, which it does not "
                f"declare (depends_on = {self._declared!r} in wmr_opt.pipeline.registry); "
                f"declare it, so that its changes re-run {self._stage!r}")

    def __getitem__(self, name: str) -> dict[str, Any]:
        self._check(name)
        return self._results[name]

    def get(self, name: str, default: Any = None) -> Any:  # noqa: D102 - Mapping.get
        self._check(name)
        return self._results.get(name, default)

    def __contains__(self, name: object) -> bool:
        self._check(str(name))
        return name in self._results

    def __iter__(self) -> Iterator[str]:
        return iter(self._results)

    def __len__(self) -> int:
        return len(self._results)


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
        The resolved run spec (the scenario file): only for a stage that declares
        ``reads_scenario``, else reading it raises :class:`UndeclaredInputError`.
    stage : str
        This stage's name.
    settings : dict
        This stage's settings (its registry entry's ``keys``), scale merged.
    out : pathlib.Path
        The run's output folder.
    folder : pathlib.Path
        This stage's folder ``OUT/<stage>`` (created).
    results : mapping
        Stage name -> ``data`` of the earlier stages this one declares (``depends_on``);
        given any mapping, kept as :class:`DeclaredResults`.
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

    run_spec: RunSpec
    stage: str
    settings: dict[str, Any]
    out: Path
    folder: Path
    results: Mapping[str, dict[str, Any]] = field(default_factory=dict)
    workers: int | None = None
    show_progress: bool = True
    echo: Callable[[str], None] = logger.info
    scheduler: str | None = None
    dask_local: int | None = None

    def __post_init__(self) -> None:
        self.results = DeclaredResults(self.stage, stage_def(self.stage).depends_on,
                                       self.results)

    @property
    def spec(self) -> RunSpec:
        """The run spec, for a stage that declares it reads the scenario.

        Raises
        ------
        UndeclaredInputError
            When the stage's registry entry has ``reads_scenario = False``.
        """
        if SCENARIO not in stage_def(self.stage).inputs:
            raise UndeclaredInputError(
                f"stage {self.stage!r} read the run spec and its scenario file, which it "
                f"does not declare (reads_scenario = False in wmr_opt.pipeline.registry); "
                f"declare it, so that scenario changes re-run {self.stage!r}")
        return self.run_spec

    def input_file(self, rel: str | Path) -> Path:
        """A file of OUT named by a stage's data: its own, or a declared stage's folder.

        Parameters
        ----------
        rel : path
            Relative to OUT (as the stages record their files), e.g.
            ``"tune/study/tuned.toml"``.

        Returns
        -------
        pathlib.Path
            ``OUT/rel`` (not checked to exist).

        Raises
        ------
        UndeclaredInputError
            When ``rel`` lies outside this stage's folder and those of its ``depends_on``.
        """
        parts = Path(rel).parts
        owner = parts[0] if parts else ""
        allowed = (self.stage, *stage_def(self.stage).depends_on)
        if owner not in allowed or ".." in parts or Path(rel).is_absolute():
            raise UndeclaredInputError(
                f"stage {self.stage!r} read {rel}, outside its folder and those of the "
                f"stages it declares (depends_on = {stage_def(self.stage).depends_on!r} in "
                f"wmr_opt.pipeline.registry)")
        return self.out / rel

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
