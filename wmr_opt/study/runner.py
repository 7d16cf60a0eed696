"""Running a study: plan stages, evaluate missing points in parallel, commit each result.

Execution back ends: a local process pool (default, one process per core, each task a
vectorised batch of several points), an existing Dask cluster (``scheduler``), a local
Dask cluster bound to 127.0.0.1 (``dask_local``), or in-process (``workers=0``). The
driver alone writes the store, one transaction per finished point. Ctrl-C stops cleanly
after committing what finished; a killed driver takes its local workers with it.
"""

from __future__ import annotations

import ctypes
import logging
import os
import signal
import sys
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from wmr_opt.errors import StudyError
from wmr_opt.study import stages
from wmr_opt.study.spec import StudySpec
from wmr_opt.study.store import StudyStore
from wmr_opt.study.version import code_version

logger = logging.getLogger(__name__)


def _die_with_parent(driver_pid: int) -> None:
    """Worker initializer: exit when the driver dies, and leave Ctrl-C to the driver.

    The driver may have died while this worker was still starting, so its pid is checked
    at once; then the kernel is asked to kill us with it (Linux), and a watchdog thread
    covers other systems.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = driver_pid
    if os.getppid() != parent:
        os._exit(1)
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL("libc.so.6", use_errno=True)
            libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except OSError:
            pass
        if os.getppid() != parent:  # died between the check and prctl
            os._exit(1)

    def watchdog() -> None:  # fallback where prctl is unavailable
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watchdog, daemon=True).start()


class _Backend(ABC):
    """Submit tasks and collect finished ones; subclasses wrap one executor."""

    name = "inline"
    workers = 1

    @property
    def in_flight(self) -> int:
        """Tasks kept submitted at once, so no worker waits while the driver commits."""
        return 3 * self.workers

    @abstractmethod
    def submit(self, task: dict[str, Any]) -> Any:
        """Start evaluating a task; returns a future."""

    @abstractmethod
    def wait_any(self, pending: set) -> tuple[set, set]:
        """Block until at least one future is done: (done, still pending)."""

    def result(self, fut: Any) -> list[dict[str, Any]]:
        """The outcomes of a finished task."""
        return fut.result()

    def abort(self, pending: set) -> None:  # noqa: B027 - nothing to stop by default
        """Stop everything at once (Ctrl-C)."""

    def close(self) -> None:  # noqa: B027 - nothing to release by default
        """Release the executor."""


class _InlineFuture:
    def __init__(self, task: dict[str, Any]) -> None:
        self.task = task


class InlineBackend(_Backend):
    """Evaluate in the driver process, one task at a time (debugging, tiny studies)."""

    def submit(self, task: dict[str, Any]) -> _InlineFuture:
        """Start evaluating a task; returns a future."""
        return _InlineFuture(task)

    def wait_any(self, pending: set) -> tuple[set, set]:
        """Block until at least one future is done: (done, still pending)."""
        fut = next(iter(pending))
        return {fut}, pending - {fut}

    def result(self, fut: _InlineFuture) -> list[dict[str, Any]]:
        """The outcomes of a finished task."""
        return stages.run_task(fut.task)


def _worker_main(conn: Any, driver_pid: int) -> None:
    """Loop of a local worker process: evaluate the tasks sent on ``conn`` until ``None``."""
    _die_with_parent(driver_pid)
    while True:
        try:
            job = conn.recv()
        except EOFError:
            return
        if job is None:
            return
        key, task = job
        conn.send((key, stages.run_task(task)))


@dataclass
class _Worker:
    proc: Any
    conn: Any
    task_key: int | None = None


class LocalPoolBackend(_Backend):
    """Spawned worker processes on this machine, each with its own pipe.

    Workers start with SIGINT ignored (a Ctrl-C in the terminal reaches the driver alone,
    which stops cleanly) and die with the driver. Each has a private pipe, so a worker
    killed at any moment (e.g. by the OOM killer) can hold no lock the others need: only
    its own task fails, a replacement starts, and the run goes on.

    Parameters
    ----------
    workers : int
        Number of worker processes.
    """

    name = "local"

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self.ctx = get_context("spawn")
        self.pool: list[_Worker] = []
        self.backlog: list[tuple[int, dict[str, Any]]] = []
        self.finished: dict[int, list[dict[str, Any]] | Exception] = {}
        self._next_key = 0
        for _ in range(workers):
            self._spawn()

    def _spawn(self) -> None:
        parent, child = self.ctx.Pipe()
        try:
            previous = signal.signal(signal.SIGINT, signal.SIG_IGN)  # inherited by the child
        except ValueError:  # not the main thread
            previous = None
        try:
            proc = self.ctx.Process(target=_worker_main, args=(child, os.getpid()),
                                    daemon=True)
            proc.start()
        finally:
            if previous is not None:
                signal.signal(signal.SIGINT, previous)
        child.close()
        self.pool.append(_Worker(proc, parent))

    def submit(self, task: dict[str, Any]) -> int:
        """Queue a task; returns its key."""
        key = self._next_key
        self._next_key += 1
        self.backlog.append((key, task))
        self._dispatch()
        return key

    def _dispatch(self) -> None:
        for w in self.pool:
            if not self.backlog:
                return
            if w.task_key is None and w.proc.exitcode is None:
                key, task = self.backlog.pop(0)
                try:
                    w.conn.send((key, task))
                    w.task_key = key
                except OSError as err:
                    self.finished[key] = RuntimeError(f"could not reach worker: {err}")

    def _retire(self, w: _Worker, why: str) -> None:
        if w.task_key is not None:
            self.finished[w.task_key] = RuntimeError(why)
        self.pool.remove(w)
        w.conn.close()
        self._spawn()

    def wait_any(self, pending: set) -> tuple[set, set]:
        """Block until at least one submitted task is done: (done, still pending)."""
        from multiprocessing.connection import wait as conn_wait

        while not (pending & self.finished.keys()):
            self._dispatch()
            busy = {w.conn: w for w in self.pool if w.task_key is not None}
            sentinels = {w.proc.sentinel: w for w in self.pool}
            for ready in conn_wait(list(busy) + list(sentinels), timeout=1.0):
                if ready in busy:
                    w = busy[ready]
                    try:
                        key, items = w.conn.recv()
                    except (EOFError, OSError):
                        continue  # the sentinel reports the death
                    self.finished[key] = items
                    w.task_key = None
            for w in list(self.pool):
                if w.proc.exitcode is not None:
                    self._retire(w, f"worker process {w.proc.pid} died "
                                    f"(exit code {w.proc.exitcode})")
        done = pending & self.finished.keys()
        return done, pending - done

    def result(self, key: int) -> list[dict[str, Any]]:
        """The outcomes of a finished task (raises if its worker died)."""
        out = self.finished.pop(key)
        if isinstance(out, Exception):
            raise out
        return out

    def abort(self, pending: set) -> None:
        """Stop everything at once (Ctrl-C)."""
        for w in self.pool:
            w.proc.kill()
        for w in self.pool:
            w.proc.join(timeout=5)
            w.conn.close()
        self.pool = []

    def close(self) -> None:
        """Stop the workers (they finish no further task)."""
        for w in self.pool:
            try:
                w.conn.send(None)
            except OSError:
                pass
        for w in self.pool:
            w.proc.join(timeout=10)
            if w.proc.exitcode is None:
                w.proc.kill()
            w.conn.close()
        self.pool = []


class DaskBackend(_Backend):
    """A Dask cluster: an existing scheduler, or a local one bound to 127.0.0.1.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler, ``tcp://HOST:PORT``.
    local_workers : int, optional
        Without ``scheduler``: start a ``LocalCluster`` of this many single-threaded worker
        processes on 127.0.0.1, dashboard off.
    """

    name = "dask"

    def __init__(self, scheduler: str | None = None, local_workers: int | None = None) -> None:
        from distributed import Client, LocalCluster

        self.cluster = None
        if scheduler:
            self.client = Client(scheduler, timeout="20s")
        else:
            import dask

            # Our own cluster: no statistical profiler sampling the workers every 10 ms.
            with dask.config.set({"distributed.worker.profile.enabled": False}):
                self.cluster = LocalCluster(n_workers=local_workers or 1,
                                            threads_per_worker=1, processes=True,
                                            host="127.0.0.1", dashboard_address=None,
                                            silence_logs=logging.ERROR)
            self.client = Client(self.cluster)
        info = self.client.scheduler_info()
        self.workers = max(1, len(info.get("workers", {})))
        self.address = self.client.scheduler.address

    def submit(self, task: dict[str, Any]) -> Any:
        """Start evaluating a task; returns a future."""
        return self.client.submit(stages.run_task, task, pure=False)

    def wait_any(self, pending: set) -> tuple[set, set]:
        """Block until at least one future is done: (done, still pending)."""
        from distributed import wait as dwait

        res = dwait(list(pending), return_when="FIRST_COMPLETED")
        return set(res.done), set(res.not_done)

    def abort(self, pending: set) -> None:
        """Stop everything at once (Ctrl-C)."""
        self.client.cancel(list(pending))
        self.close()

    def close(self) -> None:
        """Release the executor."""
        try:
            self.client.close()
        finally:
            if self.cluster is not None:
                self.cluster.close()


def make_backend(workers: int | None = None, scheduler: str | None = None,
                 dask_local: int | None = None) -> _Backend:
    """Choose the back end for a run.

    ``scheduler`` (or ``DASK_SCHEDULER_ADDRESS``) for an existing Dask cluster, a local
    Dask cluster, in-process (``workers=0``), or a local pool (default: one per core).
    """
    scheduler = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS") or None
    if scheduler or dask_local:
        return DaskBackend(scheduler, dask_local)
    n = (os.cpu_count() or 1) if workers is None else workers
    if n == 0:
        return InlineBackend()
    return LocalPoolBackend(n)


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

    def __init__(self, backend: _Backend, store: StudyStore, outcome: RunOutcome,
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
    from wmr_opt.sim.kernel import compiled_kernel

    compiled_kernel(spec.scenario["controller"]["accel_estimate"])  # compile once, here
    backend: _Backend | None = None
    progress = Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                        MofNCompleteColumn(), TextColumn("{task.fields[rate]}"),
                        TimeElapsedColumn(), TimeRemainingColumn(), console=console,
                        disable=not show_progress, transient=False)
    try:
        with progress:
            for stage in stages.KIND_STAGES[spec.kind]:
                params = stages.plan_stage(spec, stage, store)
                ids = [stages.point_id(spec.hash, version, stage, p) for p in params]
                store.register(stage, zip(ids, params, strict=True))
                todo = store.todo(ids)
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
