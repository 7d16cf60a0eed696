"""The command's log output: each warning printed once, on stderr (real subprocesses)."""

from __future__ import annotations

import subprocess
import sys

#: A channel a few centimetres wide (issue 22): the smoother falls back to a fillet over
#: the curvature bound, and the cruise timing warns that it lowers the speed.
TIGHT_MAP = """
bounds = [0.0, 0.0, 2.5, 3.0]
start = [0.3, 1.6]
goal = [2.2, 0.3]
robot_radius_m = 0.0
obstacles = [[[0.5, 0], [1, 0], [1, 1], [0.5, 1]],
             [[1.05, 0.8], [1.55, 0.8], [1.55, 3], [1.05, 3]]]
"""


def test_a_warning_logged_twice_is_printed_once():
    script = ("import logging\nfrom wmr_opt.cli import configure_logging\n"
              "configure_logging(0)\nlog = logging.getLogger('wmr_opt.some.module')\n"
              "log.warning('speed lowered to %.3g m/s', 0.009)\n"
              "log.warning('speed lowered to %.3g m/s', 0.009)\n"
              "log.warning('another warning')\nlog.info('not shown at -v 0')\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stderr.splitlines() == [
        "WARNING wmr_opt.some.module: speed lowered to 0.009 m/s",
        "WARNING wmr_opt.some.module: another warning"]


def test_plan_says_each_warning_once(tmp_path):
    path = tmp_path / "tight.toml"
    path.write_text(TIGHT_MAP)
    done = subprocess.run([sys.executable, "-m", "wmr_opt", "plan", str(path)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    warnings = [line for line in done.stderr.splitlines() if line.startswith("WARNING")]
    assert warnings, done.stderr  # this map makes the planner warn
    assert len(warnings) == len(set(warnings)), done.stderr
