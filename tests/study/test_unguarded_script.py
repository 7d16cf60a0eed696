"""``run_study`` with worker processes from a plain script, with and without a main guard.

Spawned workers used to run the caller's script again; without the guard every worker then
called ``run_study`` itself and died ("An attempt has been made to start a new process
before the current process has finished its bootstrapping phase"), the study's points
failed, and the script's own output was repeated once per worker.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SPEC = ROOT / "studies" / "quickstart_montecarlo.toml"

BODY = """\
import json
import os
from wmr_opt.study.runner import run_study
from wmr_opt.study.spec import load_spec

print("script body ran in", os.getpid(), flush=True)
"""

CALL = """\
outcome = run_study(load_spec({spec!r}), {out!r}, {backend}, show_progress=False)
print(json.dumps({{"status": outcome.status, "backend": outcome.backend,
                  "failed": outcome.failed, "complete": outcome.complete}}))
"""


@pytest.mark.integration
@pytest.mark.parametrize(("guarded", "backend"), [(False, "local"), (True, "local"),
                                                  (False, "dask")],
                         ids=["unguarded", "guarded", "unguarded-dask-local"])
def test_a_plain_script_runs_a_study_in_worker_processes(tmp_path, guarded, backend):
    how = "workers=2" if backend == "local" else "dask_local=1"
    call = CALL.format(spec=str(SPEC), out=str(tmp_path / "out"), backend=how)
    if guarded:
        call = 'if __name__ == "__main__":\n' + textwrap.indent(call, "    ")
    script = tmp_path / "study_script.py"
    script.write_text(BODY + call)
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          cwd=tmp_path, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "bootstrapping" not in done.stderr
    lines = done.stdout.splitlines()
    # the script's body ran once, in the driver: no worker re-ran it
    assert sum(line.startswith("script body ran") for line in lines) == 1
    result = json.loads(lines[-1])
    assert result["backend"] == backend  # worker processes, not a silent in-process run
    assert result["failed"] == 0 and result["complete"] is True
    assert result["status"]["done"] == result["status"]["total"] > 0
