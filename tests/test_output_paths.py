"""An output path that cannot be written: one line naming it and exit status 2, before any work.

Every command with an output path is given a path under a regular file and one under
``/sys`` (which root cannot write either; a 0555 folder would not do, the tests run as
root). The inputs are real, so without the check each command would do its work first.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from wmr_opt.cli import cli
from wmr_opt.control.tuned import tuned_document, write_tuned
from wmr_opt.sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"
POINTS = ROOT / "tests" / "data" / "calibration" / "tsai" / "cc_cd.dat"
CAMERA = STUDIES / "cameras" / "willson_star1.toml"


def _tuned(tmp_path: Path) -> Path:
    scenario = load_scenario(STUDIES / "paper.toml")
    verification = {"passed": True, "verified_under": {"control_period_s": 0.001,
                                                       "measurement": {"model": "ideal"}}}
    path = tmp_path / "tuned.toml"
    write_tuned(path, tuned_document(scenario.controller, scenario.nominal,
                                     scenario.uncertainty, verification, {"study": "test"}))
    return path


#: (command line before the path, the flag, whether the path is a file, after the path).
COMMANDS = {
    "simulate --plot": (["simulate", str(STUDIES / "paper.toml"), "--plot"], "--plot", False),
    "study run --out": (["study", "run", str(STUDIES / "monte_carlo_smoke.toml"), "--out"],
                        "--out", False),
    "run --out": (["run", str(STUDIES / "paper_smoke.toml"), "--quiet", "--out"], "--out",
                  False),
    "plan --plot": (["plan", str(STUDIES / "maps" / "paper_map.toml"), "--plot"], "--plot",
                    True),
    "calibrate --out": (["calibrate", "--points", str(POINTS), "--camera", str(CAMERA),
                         "--out"], "--out", True),
    "calibrate --report": (["calibrate", "--points", str(POINTS), "--camera", str(CAMERA),
                            "--report"], "--report", False),
    "deploy export --out": (["deploy", "export", "TUNED", "--out"], "--out", False),
    "analyze --plot": (["analyze", str(STUDIES / "examples" / "camera_25hz.toml"),
                        "--no-borders", "--plot"], "--plot", False),
}


@pytest.mark.parametrize("where", ["under a file", "under /sys"])
@pytest.mark.parametrize("command", list(COMMANDS))
def test_an_unwritable_output_path_is_one_line_and_exit_2(command, where, tmp_path):
    args, flag, is_file = COMMANDS[command]
    args = [str(_tuned(tmp_path)) if a == "TUNED" else a for a in args]
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder\n")
    base = blocker if where == "under a file" else Path("/sys/wmr_opt_test")
    target = base / ("out.png" if is_file and command.startswith("plan") else
                     "out.toml" if is_file else "out")
    res = CliRunner().invoke(cli, [*args, str(target)])
    assert res.exit_code == 2, res.output
    assert isinstance(res.exception, SystemExit)  # not a traceback
    lines = res.output.strip().splitlines()
    assert len(lines) == 1, res.output
    assert lines[0].startswith(f"wmr-opt: error: {flag}: cannot write")
    assert str(target) in lines[0]
    why = f"{blocker} is a file, not a folder" if where == "under a file" else \
        "permission denied"
    assert lines[0].endswith(why), lines[0]
