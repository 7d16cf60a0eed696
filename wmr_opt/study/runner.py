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
from wmr_opt.study import certify, stages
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
    wall_seconds: float = 0.0
    backend: str = ""
    stages: list[str] = field(default_factory=list)
    stopped_early: str = ""


class _StageRun:
    """Keep a back end busy with one stage's tasks and commit every outcome as it comes.

    A task whose worker died (or could not be submitted: a broken pool) has its points
    recorded as failed, to be retried on the next run.
    """

    def __init__(self, backend: Backend, store: StudyStore, outcome: RunOutcome,
                 on_commit: Callable[[int], None] | None,
                 tasks: Iterator[dict[str, Any]],
                 stop: certify.StopRule | None = None) -> None:
        self.backend, self.store, self.outcome = backend, store, outcome
        self.on_commit, self.tasks, self.stop = on_commit, tasks, stop
        self.pending: set = set()
        self.submitted: dict[Any, dict[str, Any]] = {}
        self.done = 0
        self.failed = 0
        self.broken = False
        self.stopped = False
        self.start = time.perf_counter()

    def rate(self) -> float:
        """Points finished per second in this stage."""
        return self.done / max(1e-9, time.perf_counter() - self.start)

    def _submit_next(self) -> None:
        task = None if (self.broken or self.stopped) else next(self.tasks, None)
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
                self.done += 1
                if self.stop is not None and self.stop.add(item["result"]):
                    self.stopped = True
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
                if self.stopped:  # the rest cannot change the verdict: run none of it
                    dropped = self.backend.discard(self.pending)
                    self.pending -= dropped
                    for fut in dropped:
                        self.submitted.pop(fut, None)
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


@dataclass
class _RunContext:
    """What the stages of one run share: the back end (started on first need), the bars."""

    outcome: RunOutcome
    progress: Progress
    on_commit: Callable[[int], None] | None
    make: Callable[[], Backend]
    backend: Backend | None = None

    def backend_for(self) -> Backend:
        """The run's back end, started now if no stage needed one yet."""
        if self.backend is None:
            self.backend = self.make()
            self.outcome.backend = self.backend.name
        return self.backend


def _stop_early(spec: StudySpec, stage: str, store: StudyStore,
                rule: certify.StopRule | None, outcome: RunOutcome) -> None:
    """Keep a certification's stop in the store (its unrun points dropped)."""
    if rule is None or not rule.fired():
        return
    record = rule.record(store)
    store.stop_stage(stage, record)
    outcome.stopped_early = record["verdict"]
    logger.info("%s: stopped early: %s", spec.name, record["verdict"])


def _run_stage(spec: StudySpec, stage: str, store: StudyStore, version: str,
               ctx: _RunContext) -> bool:
    """Plan, register and run one stage; False when later stages must wait (failures)."""
    ids, todo = _register_stage(spec, stage, store, version)
    rule = certify.stop_rule(spec.kind, spec.params, stage, store)
    if todo and rule is not None and rule.fired():  # a resumed run that had to stop
        _stop_early(spec, stage, store, rule, ctx.outcome)
        ids, todo = _register_stage(spec, stage, store, version)
    ctx.outcome.stages.append(stage)
    bar = ctx.progress.add_task(f"{spec.name}: {stage}", total=len(ids),
                                completed=len(ids) - len(todo), rate="")
    if not todo:
        return True
    backend = ctx.backend_for()
    per_task = stages.points_per_task(spec, stage, len(todo), backend.workers)
    run = _StageRun(backend, store, ctx.outcome, ctx.on_commit,
                    _tasks(spec, stage, store, todo, per_task), rule)
    try:
        run.execute(ctx.progress, bar, len(ids) - len(todo))
    except KeyboardInterrupt:
        ctx.outcome.interrupted = True
        backend.abort(run.pending)
        ctx.backend = None
        return False
    ctx.outcome.failed += run.failed
    if run.failed:
        return False  # later stages need this one complete; failed points retry
    if run.stopped:
        _stop_early(spec, stage, store, rule, ctx.outcome)
    return True


def run_study(spec: StudySpec, out_dir: str | Path, *, fresh: bool = False,
              workers: int | None = None, scheduler: str | None = None,
              dask_local: int | None = None, show_progress: bool = True,
              console: Console | None = None,
              on_commit: Callable[[int], None] | None = None) -> RunOutcome:
    """Run (or resume) a study into ``out_dir``.

    A certification (``[montecarlo] target_failure_probability``) stops once its
    failures make the target unreachable: the chunks not run are dropped from the
    store, and ``RunOutcome.stopped_early`` holds the verdict.

    Parameters
    ----------
    spec : StudySpec
        The resolved spec.
    out_dir : path
        Output folder; the store is ``out_dir/store.sqlite``.
    fresh : bool
        Discard an existing store (also one written by another spec).
    workers : int, optional
        Local worker processes (default: CPU count; 0 runs in-process). They do not
        re-run the caller's script, so a plain script needs no
        ``if __name__ == "__main__":`` guard.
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
    ctx = _RunContext(outcome, stage_progress(console, show_progress), on_commit,
                      lambda: make_backend(workers, scheduler, dask_local))
    try:
        with ctx.progress:
            for stage in stages.KIND_STAGES[spec.kind]:
                if not _run_stage(spec, stage, store, version, ctx):
                    break
    finally:
        if ctx.backend is not None:
            ctx.backend.close()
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
