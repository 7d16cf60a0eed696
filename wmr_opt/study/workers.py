"""Process control of local study workers: they leave Ctrl-C to the driver and die with it.

Each worker is a spawned process with a private pipe; :func:`worker_main` is its loop.
Workers start without re-running the caller's script (:func:`caller_script_hidden`), so
:func:`~wmr_opt.study.runner.run_study` works from a plain script with no
``if __name__ == "__main__":`` guard.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time
import types
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from wmr_opt.study import stages


def die_with_parent(driver_pid: int) -> None:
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


@contextmanager
def caller_script_hidden() -> Iterator[None]:
    """Start spawned processes that do not re-run the caller's ``__main__`` script.

    A spawned child normally runs the parent's main script again (as ``__mp_main__``) so
    that objects defined there can be unpickled; a script that calls ``run_study`` at its
    top level, without an ``if __name__ == "__main__":`` guard, then calls it again in
    every worker, which fails ("An attempt has been made to start a new process before
    the current process has finished its bootstrapping phase") and repeats the script's
    side effects. A study worker needs nothing from ``__main__`` (its target is
    :func:`worker_main`, its tasks are plain dicts), so while a process starts the main
    module is replaced by an empty one: the child's start-up data then names no script.
    Guarded scripts, ``python -c`` and notebooks start the same workers. The replacement
    is process-wide and lasts while the processes start (the driver's thread waits).
    """
    main = sys.modules.get("__main__")
    sys.modules["__main__"] = types.ModuleType("__main__")  # no __file__, no __spec__
    try:
        yield
    finally:
        if main is None:
            del sys.modules["__main__"]
        else:
            sys.modules["__main__"] = main


def worker_main(conn: Any, driver_pid: int) -> None:
    """Loop of a local worker process: evaluate the tasks sent on ``conn`` until ``None``."""
    die_with_parent(driver_pid)
    while True:
        try:
            job = conn.recv()
        except EOFError:
            return
        if job is None:
            return
        key, task = job
        conn.send((key, stages.run_task(task)))
