"""Running a study: plan stages, evaluate missing points in parallel, commit each result.

Execution back ends: a local process pool (default, one process per core, each task a
vectorised batch of several points), an existing Dask cluster (``scheduler``), a local
Dask cluster bound to 127.0.0.1 (``dask_local``), or in-process (``workers=0``). The
driver alone writes the store, one transaction per finished point. Ctrl-C stops cleanly
after committing what finished; a killed driver takes its local workers with it.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import Progress

from wmr_opt.errors import StudyError, WmrOptError
from wmr_opt.sim.batch import precompile
from wmr_opt.study import stages
from wmr_opt.study.backends import Backend, make_backend
from wmr_opt.study.progress import stage_progress
from wmr_opt.study.spec import StudySpec
from wmr_opt.study.store import StudyStore
from wmr_opt.study.version import code_version

logger = logging.getLogger(__name__)


@dataclass
class RunOutcome:
    """What :func:`run_study` did."""

    out_dir: Path
    status: dict[str, int]
    computed: int = 0
    failed: int = 0
    interrupted: bool = False
    complete: bool = False
    sim_seconds: float = 0.0
    wall_seconds: float = 0.0
    backend: str = ""
    stages: list[str] = field(default_factory=list)


class _StageRun:
    """Keep a back end busy with one stage's tasks and commit every outcome as it comes.

    A task whose worker died (or could not be submitted: a broken pool) has its points
    recorded as failed, to be retried on the next run.
    """

    def __init__(self, backend: Backend, store: StudyStore, outcome: RunOutcome,
                 on_commit: Callable[[int], None] | None,
                 tasks: Iterator[dict[str, Any]]) -> None:
        self.backend, self.store, self.outcome = backend, store, outcome
        self.on_commit, self.tasks = on_commit, tasks
        self.pending: set = set()
        self.submitted: dict[Any, dict[str, Any]] = {}
        self.done = 0
        self.failed = 0
        self.broken = False
        self.start = time.perf_counter()

    def rate(self) -> float:
        """Points finished per second in this stage."""
        return self.done / max(1e-9, time.perf_counter() - self.start)

    def _submit_next(self) -> None:
        task = None if self.broken else next(self.tasks, None)
        if task is None:
            return
        try:
            fut = self.backend.submit(task)
        except Exception as err:  # noqa: BLE001 - e.g. a broken pool
            self.broken = True
            self._record([{"id": p["id"], "ok": False, "error": f"not run: {err!r}"}
                          for p in task["points"]])
            return
        self.pending.add(fut)
        self.submitted[fut] = task

    def _record(self, items: list[dict[str, Any]]) -> None:
        for item in items:
            if item["ok"]:
                self.store.commit_result(item["id"], item["result"], item["elapsed_s"])
                self.outcome.sim_seconds += item["elapsed_s"]
                self.done += 1
            else:
                self.store.commit_failure(item["id"], item["error"])
                self.failed += 1
                logger.error("point %s failed: %s", item["id"], item["error"].splitlines()[0])
            self.outcome.computed += 1
            if self.on_commit is not None:
                self.on_commit(self.outcome.computed)

    def execute(self, progress: Progress, bar: Any, already_done: int) -> None:
        """Run every task of the stage, advancing ``bar`` from ``already_done``."""
        for _ in range(self.backend.in_flight):
            self._submit_next()
        while self.pending:
            finished, self.pending = self.backend.wait_any(self.pending)
            for fut in finished:
                task = self.submitted.pop(fut, {"points": []})
                try:
                    items = self.backend.result(fut)
                except Exception as err:  # noqa: BLE001 - a worker died mid-task
                    self.broken = self.broken or "Broken" in type(err).__name__
                    msg = f"worker failed: {type(err).__name__}: {err}"
                    items = [{"id": p["id"], "ok": False, "error": msg}
                             for p in task["points"]]
                self._record(items)
                self._submit_next()
            progress.update(bar, completed=already_done + self.done,
                            rate=f"{self.rate():.1f} pts/s")


def _tasks(spec: StudySpec, stage: str, store: StudyStore, todo: list[str],
           per_task: int) -> Iterator[dict[str, Any]]:
    records = {r.id: r for r in store.points(stage=stage)}
    kp = stages.kind_params_for_stage(spec, stage)
    for k in range(0, len(todo), per_task):
        ids = todo[k:k + per_task]
        yield {"stage": stage, "scenario": spec.scenario, "criteria": spec.criteria,
               "kind_params": kp,
               "points": [{"id": i, "params": records[i].params} for i in ids]}


def _register_stage(spec: StudySpec, stage: str, store: StudyStore, version: str
                    ) -> tuple[list[str], list[str]]:
    """Plan a stage's points, register them in the store; returns (all ids, ids to do)."""
    params = stages.plan_stage(spec, stage, store)
    ids = [stages.point_id(spec.hash, version, stage, p) for p in params]
    store.register(stage, zip(ids, params, strict=True))
    return ids, store.todo(ids)


def _precompile(spec: StudySpec) -> None:
    """Compile the batches' kernels once, here, not in every worker (one per condition)."""
    overrides = [c["scenario"] for c in spec.conditions] or [None]
    for override in overrides:
        try:
            scenario = stages.point_scenario(spec.scenario, override)
            precompile(scenario.reference, scenario.controller_parameters(),
                       scenario.settings())
        except WmrOptError as err:  # the workers record it per point
            logger.warning("scenario cannot be built in the driver: %s", err)


def run_study(spec: StudySpec, out_dir: str | Path, *, fresh: bool = False,
              workers: int | None = None, scheduler: str | None = None,
              dask_local: int | None = None, show_progress: bool = True,
              console: Console | None = None,
              on_commit: Callable[[int], None] | None = None) -> RunOutcome:
    """Run (or resume) a study into ``out_dir``.

    Parameters
    ----------
    spec : StudySpec
        The resolved spec.
    out_dir : path
        Output folder; the store is ``out_dir/store.sqlite``.
    fresh : bool
        Discard an existing store (also one written by another spec).
    workers : int, optional
        Local worker processes (default: CPU count; 0 runs in-process).
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://HOST:PORT``).
    dask_local : int, optional
        Start a local Dask cluster with this many workers on 127.0.0.1.
    show_progress : bool
        Show a progress bar on stderr.
    console : rich.console.Console, optional
        Where the progress bar is drawn (default: stderr).
    on_commit : callable, optional
        Called with the number of points committed so far (tests use it to interrupt).

    Returns
    -------
    RunOutcome
    """
    t_start = time.perf_counter()
    version = code_version()
    store = StudyStore(out_dir, spec.hash, spec.resolved, version, fresh=fresh)
    outcome = RunOutcome(Path(out_dir), store.status())
    console = console or Console(stderr=True)

    _precompile(spec)
    backend: Backend | None = None
    progress = stage_progress(console, show_progress)
    try:
        with progress:
            for stage in stages.KIND_STAGES[spec.kind]:
                ids, todo = _register_stage(spec, stage, store, version)
                outcome.stages.append(stage)
                bar = progress.add_task(f"{spec.name}: {stage}", total=len(ids),
                                        completed=len(ids) - len(todo), rate="")
                if not todo:
                    continue
                if backend is None:
                    backend = make_backend(workers, scheduler, dask_local)
                    outcome.backend = backend.name
                per_task = stages.points_per_task(spec, stage, len(todo), backend.workers)
                run = _StageRun(backend, store, outcome, on_commit,
                                _tasks(spec, stage, store, todo, per_task))
                try:
                    run.execute(progress, bar, len(ids) - len(todo))
                except KeyboardInterrupt:
                    outcome.interrupted = True
                    backend.abort(run.pending)
                    backend = None
                    break
                failed_here = run.failed
                outcome.failed += failed_here
                if failed_here:
                    break  # later stages need this one complete; failed points retry
    finally:
        if backend is not None:
            backend.close()
        outcome.status = store.status()
        outcome.complete = (not outcome.interrupted and outcome.failed == 0
                            and len(outcome.stages) == len(stages.KIND_STAGES[spec.kind])
                            and outcome.status["done"] == outcome.status["total"])
        store.close()
        outcome.wall_seconds = time.perf_counter() - t_start
    return outcome


def require_store(out_dir: str | Path) -> StudyStore:
    """Open an existing store for reading (status, export, report)."""
    path = Path(out_dir)
    if not (path / "store.sqlite").exists():
        raise StudyError(f"{path}: no study store here (expected {path / 'store.sqlite'})")
    return StudyStore(path)
