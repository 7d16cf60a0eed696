"""Ctrl-C during ``wmr-opt run``: exit status 130, finished study points kept, and the next
run computes only the rest.

The run is a Monte Carlo stage alone (``--only montecarlo``) big enough to be stopped
half-way. The signal is sent once a point is committed and the worker processes are frozen
(SIGSTOP), so the run cannot finish first, however fast or loaded the machine.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from wmr_opt.report.run_layout import read_result

STUDIES = Path(__file__).resolve().parents[2] / "studies"

pytestmark = pytest.mark.integration


def _done(store: Path) -> int:
    try:
        with sqlite3.connect(store, timeout=5) as db:
            return db.execute("SELECT COUNT(*) FROM points WHERE status = 'done'").fetchone()[0]
    except sqlite3.Error:
        return 0  # not created yet


def _workers(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        for child in (task / "children").read_text().split():
            try:
                if "spawn_main" in Path(f"/proc/{child}/cmdline").read_text():
                    out.append(int(child))
            except OSError:
                pass
    return out


def test_ctrl_c_keeps_finished_points_and_the_next_run_computes_the_rest(tmp_path):
    spec = tmp_path / "big_mc.toml"
    spec.write_text(f'[run]\nextends = "{STUDIES / "paper_smoke.toml"}"\n'
                    '[run.montecarlo]\n"study.points_per_task" = 1\n'
                    '"montecarlo.samples" = 6400\n"montecarlo.batch" = 100\n')
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "wmr_opt", "run", str(spec), "--out", str(out), "--quiet",
           "--workers", "2", "--only", "montecarlo"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    store = out / "montecarlo" / "study" / "store.sqlite"
    t0, frozen = time.time(), []
    while time.time() - t0 < 300:  # wait on state: a committed point and live workers
        assert proc.poll() is None, proc.communicate()
        workers = _workers(proc.pid)
        if workers and _done(store) > 0:
            for w in workers:
                os.kill(w, signal.SIGSTOP)
            frozen = workers
            break
        time.sleep(0.05)
    assert frozen, "no point committed in 300 s"
    done_before = _done(store)
    proc.send_signal(signal.SIGINT)
    for w in frozen:
        try:
            os.kill(w, signal.SIGCONT)
        except ProcessLookupError:
            pass
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr
    assert read_result(out, "montecarlo") is None  # the stage did not finish
    kept = _done(store)
    assert kept >= done_before

    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    data = read_result(out, "montecarlo")["data"]
    assert data["points"] - data["computed"] >= kept  # the kept points were not redone
    assert data["computed"] > 0


def test_the_study_stages_run_on_a_local_dask_cluster(tmp_path):
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "wmr_opt", "run", str(STUDIES / "paper_smoke.toml"), "--out",
           str(out), "--quiet", "--dask-local", "1", "--only", "sweep"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    data = read_result(out, "sweep")["data"]
    assert "dask" in data["backend"] and data["computed"] == data["points"] > 0
