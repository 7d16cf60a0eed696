"""Process control of local study workers: they leave Ctrl-C to the driver and die with it.

Each worker is a spawned process with a private pipe; :func:`worker_main` is its loop.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time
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
