"""Execution back ends of a study: in-process, a local process pool, or Dask.

Each back end submits tasks (see :func:`wmr_opt.study.stages.run_task`) and hands back
finished ones; the driver (:mod:`wmr_opt.study.runner`) alone writes the store. Dask is
an optional dependency (the ``dask`` extra), imported only when a Dask back end is asked
for.
"""

from __future__ import annotations

import logging
import os
import signal
from abc import ABC, abstractmethod
from dataclasses import dataclass
from multiprocessing import get_context
from typing import Any

from wmr_opt.errors import StudyError
from wmr_opt.study import stages
from wmr_opt.study.workers import caller_script_hidden, worker_main

logger = logging.getLogger(__name__)


class Backend(ABC):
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

    def discard(self, pending: set) -> set:
        """Drop the tasks of ``pending`` not started yet; returns those dropped.

        By default none is dropped (each is waited for).
        """
        return set()

    def abort(self, pending: set) -> None:  # noqa: B027 - nothing to stop by default
        """Stop everything at once (Ctrl-C)."""

    def close(self) -> None:  # noqa: B027 - nothing to release by default
        """Release the executor."""


class _InlineFuture:
    def __init__(self, task: dict[str, Any], seq: int) -> None:
        self.task = task
        self.seq = seq


class InlineBackend(Backend):
    """Evaluate in the driver process, one task at a time (debugging, tiny studies)."""

    def __init__(self) -> None:
        self._submitted = 0

    def submit(self, task: dict[str, Any]) -> _InlineFuture:
        """Start evaluating a task; returns a future."""
        self._submitted += 1
        return _InlineFuture(task, self._submitted)

    def wait_any(self, pending: set) -> tuple[set, set]:
        """The earliest submitted future (tasks run in plan order): (done, still pending)."""
        fut = min(pending, key=lambda f: f.seq)
        return {fut}, pending - {fut}

    def result(self, fut: _InlineFuture) -> list[dict[str, Any]]:
        """The outcomes of a finished task."""
        return stages.run_task(fut.task)

    def discard(self, pending: set) -> set:
        """Drop every pending task (none has started: they run when collected)."""
        return set(pending)


@dataclass
class _Worker:
    proc: Any
    conn: Any
    task_key: int | None = None


class LocalPoolBackend(Backend):
    """Spawned worker processes on this machine, each with its own pipe.

    Workers start with SIGINT ignored (a Ctrl-C in the terminal reaches the driver alone,
    which stops cleanly) and die with the driver; they do not re-run the caller's script
    (:func:`~wmr_opt.study.workers.caller_script_hidden`), so a plain script without an
    ``if __name__ == "__main__":`` guard can run a study. Each has a private pipe, so a worker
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
            proc = self.ctx.Process(target=worker_main, args=(child, os.getpid()),
                                    daemon=True)
            with caller_script_hidden():  # works from a script without a __main__ guard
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

    def discard(self, pending: set) -> set:
        """Drop the pending tasks no worker has taken yet; returns their keys."""
        dropped = {key for key, _ in self.backlog if key in pending}
        self.backlog = [(key, task) for key, task in self.backlog if key not in dropped]
        return dropped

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


class DaskBackend(Backend):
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
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise StudyError("a Dask back end (--scheduler, --dask-local or "
                             "$DASK_SCHEDULER_ADDRESS) needs Dask: pip install "
                             "'wmr-opt[dask]'") from None

        self.cluster = None
        if scheduler:
            self.client = Client(scheduler, timeout="20s")
        else:
            import dask

            # Our own cluster: no statistical profiler sampling the workers every 10 ms.
            with dask.config.set({"distributed.worker.profile.enabled": False}), \
                    caller_script_hidden():  # its nannies spawn the workers meanwhile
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

    def discard(self, pending: set) -> set:
        """Cancel the pending tasks not finished yet; returns them."""
        dropped = {f for f in pending if not f.done()}
        if dropped:
            self.client.cancel(list(dropped))
        return dropped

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
                 dask_local: int | None = None) -> Backend:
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
