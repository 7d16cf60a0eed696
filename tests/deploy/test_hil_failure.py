"""``deploy hil`` fails with an exit status: a tripped board, a divergence, lost replies.

The real-time tests run a real emulator (the firmware's C on a pty, in its own process)
and ``wmr-opt deploy hil`` in another; they wait for the HIL's progress lines (one every
:data:`~wmr_opt.deploy.hil.PROGRESS_EVERY` torque commands, at ``-v``), then stop one of
the two processes with SIGSTOP for a while and let it go on with SIGCONT.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from click.testing import CliRunner

from wmr_opt.cli import cli
from wmr_opt.commands.deploy import HIL_EXIT_CODES
from wmr_opt.deploy.emulator import emulator_process, gain_set_hash
from wmr_opt.deploy.hil import PROGRESS_EVERY, LossLimit, default_loss_limit, run_hil
from wmr_opt.deploy.hil_check import lockstep_check
from wmr_opt.errors import ConfigError
from wmr_opt.sim.scenario import load_scenario

PAPER = Path(__file__).resolve().parents[2] / "studies" / "paper.toml"
PERIOD_S = 0.005


def scenario_file(tmp_path: Path, period_s: float = PERIOD_S, duration_s: float = 3.0,
                  extra: tuple[tuple[str, str], ...] = (), name: str = "hil.toml") -> Path:
    """studies/paper.toml at ``period_s`` for ``duration_s``, with a boundary layer."""
    text = PAPER.read_text()
    for old, new in (("control_period_s = 0.001", f"control_period_s = {period_s}"),
                     ("duration_s = 20.0", f"duration_s = {duration_s}"),
                     ("rms_after_s = 5.0", "rms_after_s = 0.5"),
                     ("boundary_layer = [0.0, 0.0]", "boundary_layer = [0.05, 0.05]"),
                     *extra):
        assert old in text, old
        text = text.replace(old, new, 1)
    path = tmp_path / name
    path.write_text(text)
    return path


def _hil_process(scenario: Path, port: str, *args: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "wmr_opt", "-v", "deploy", "hil", str(scenario),
           "--port", port, "--json", *args]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_commands(proc: subprocess.Popen, count: int, must: bool = True) -> bool:
    """Read the HIL's stderr until it says it has sent ``count`` torque commands.

    Returns False when the HIL ended before (a failure unless ``must`` is False).
    """
    seen = []
    for line in proc.stderr:
        seen.append(line)
        got = re.search(r"(\d+) torque commands sent", line)
        if got and int(got.group(1)) >= count:
            return True
    if must:
        pytest.fail(f"the HIL ended before {count} torque commands: {''.join(seen)[-2000:]}")
    return False


def _finish(proc: subprocess.Popen) -> tuple[dict, str]:
    out, err = proc.communicate(timeout=120)
    return json.loads(out), err


@pytest.mark.integration
def test_a_stalled_host_trips_the_board_and_fails_the_run(tmp_path):
    path = scenario_file(tmp_path)
    with emulator_process(path) as port:
        proc = _hil_process(path, port, "--max-lost", "100%")  # only the trip counts here
        try:
            _wait_for_commands(proc, PROGRESS_EVERY)
            os.kill(proc.pid, signal.SIGSTOP)
            time.sleep(0.5)  # the stall: five times the board's 100 ms watchdog
            os.kill(proc.pid, signal.SIGCONT)
            result, err = _finish(proc)
            # the trip latches: the next run is refused, saying what to do
            again = CliRunner().invoke(cli, ["deploy", "hil", str(path), "--port", port])
        finally:
            if proc.poll() is None:
                os.kill(proc.pid, signal.SIGCONT)
                proc.kill()
                proc.wait()
    assert again.exit_code == 2 and again.stderr.strip().endswith(
        "board refused ARM (fault code 1: it is tripped or e-stopped, and a trip latches until "
        "CLEAR_FAULT or a reset: restart the emulator, or reset the board)"), again.output
    assert proc.returncode == HIL_EXIT_CODES["watchdog_tripped"] == 6, err
    assert result["passed"] is False and result["failure"] == "watchdog_tripped"
    # it stopped where the stall was, after the commands it had reported, before the end
    stopped = result["stopped_at_s"]
    assert (PROGRESS_EVERY - 1) * PERIOD_S <= stopped < 3.0
    assert result["failure_message"].startswith(f"the run stopped at t = {stopped:.3f} s of 3 s")
    assert "watchdog tripped" in result["failure_message"]
    assert result["link"]["watchdog_trips"] == 1
    assert result["link"]["torque_commands"] == round(stopped / PERIOD_S) + 1
    assert result["metrics"]["diverged"] == [False]  # the loop was fine: the link was not


@contextlib.contextmanager
def _emulator(path: Path) -> Iterator[tuple[subprocess.Popen, str]]:
    """A real-time emulator in a child process of its own; (the process, its pty)."""
    proc = subprocess.Popen([sys.executable, "-m", "wmr_opt.deploy.emulator", "--scenario",
                             str(path)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                            text=True)
    try:
        port = proc.stdout.readline().strip()
        assert port.startswith("/dev/"), port
        yield proc, port
    finally:
        os.kill(proc.pid, signal.SIGCONT)
        proc.terminate()
        proc.wait(timeout=10)
        proc.stdout.close()


@pytest.mark.integration
def test_replies_lost_beyond_max_lost_fail_the_run(tmp_path):
    path = scenario_file(tmp_path)
    with _emulator(path) as (emulator, port):
        proc = _hil_process(path, port, "--max-lost", "3")
        try:
            # on a loaded machine replies come late (after 0.8 periods) by themselves, and
            # the run may fail before the board is stopped: the same failure, the same check
            if _wait_for_commands(proc, PROGRESS_EVERY, must=False):
                os.kill(emulator.pid, signal.SIGSTOP)
                time.sleep(0.04)  # the board answers nothing for 8 periods, < its watchdog
                os.kill(emulator.pid, signal.SIGCONT)
            result, err = _finish(proc)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert proc.returncode == HIL_EXIT_CODES["lost_replies"] == 7, err
    assert result["passed"] is False and result["failure"] == "lost_replies"
    assert result["link"]["max_lost"] == 3 and result["link"]["lost_frames"] >= 4
    assert "4 replies were lost, more than --max-lost 3 allows" in result["failure_message"]
    assert result["stopped_at_s"] < 3.0


def test_a_diverging_run_fails_and_says_when(tmp_path):
    path = scenario_file(tmp_path, period_s=0.01, duration_s=1.0, extra=(
        ("wheel_torque_limit_Nm = 0.0   #", "wheel_torque_limit_Nm = 0.3   #"),
        ("speed_mps = 0.1", "speed_mps = 1.0"),
        ("error_bound_m = 5.0", "error_bound_m = 0.05")))
    done = CliRunner().invoke(cli, ["deploy", "hil", str(path), "--lockstep", "--json"])
    assert done.exit_code == HIL_EXIT_CODES["diverged"] == 5, done.output
    result = json.loads(done.stdout)
    assert result["passed"] is False and result["failure"] == "diverged"
    assert result["metrics"]["diverged"] == [True]
    assert result["stopped_at_s"] == result["metrics"]["diverged_at_s"][0] > 0
    text = CliRunner().invoke(cli, ["deploy", "hil", str(path), "--lockstep"])
    assert text.exit_code == 5
    lines = text.stdout.splitlines()
    assert lines[0] == (f"deploy hil: FAILED: the run stopped at t = "
                        f"{result['stopped_at_s']:.3f} s of 1 s: the run diverged (the "
                        f"tracking error left simulation.error_bound_m or stopped being "
                        f"finite)")
    assert lines[1].startswith(f"metrics of the {result['stopped_at_s']:g} s that ran")


@pytest.mark.integration
def test_a_run_that_goes_to_its_end_passes(tmp_path):
    path = scenario_file(tmp_path, period_s=0.01, duration_s=0.5)
    done = CliRunner().invoke(cli, ["deploy", "hil", str(path), "--lockstep"])
    assert done.exit_code == 0, done.output
    assert done.stdout.splitlines()[0] == ("deploy hil: passed (0.5 s, 50 torque commands, "
                                           "0 replies lost)")


def test_help_names_the_exit_statuses():
    text = CliRunner().invoke(cli, ["deploy", "hil", "--help"]).stdout
    for why, code in HIL_EXIT_CODES.items():
        assert re.search(rf"^\s+{code}\s+\S", text, re.M), why
    words = " ".join(text.split())
    assert "--max-lost N|P%" in words and "[default: 0 with --lockstep, 1% in real time]" in words


@pytest.mark.parametrize(("text", "commands", "allowed"), [
    ("0", 2400, 0), ("3", 10, 3), ("1%", 2400, 24), ("1%", 99, 0), ("100%", 50, 50),
    ("0.5%", 1000, 5)])
def test_max_lost_is_a_count_or_a_share(text, commands, allowed):
    assert LossLimit.parse(text).allowed(commands) == allowed


@pytest.mark.parametrize("text", ["x", "-1", "1.5", "101%", "%", "nan%"])
def test_max_lost_refuses_what_it_cannot_read(text):
    with pytest.raises(ConfigError, match="--max-lost: expected a count"):
        LossLimit.parse(text)


def test_max_lost_defaults():
    assert default_loss_limit(lockstep=True).allowed(2400) == 0
    assert default_loss_limit(lockstep=False).allowed(2400) == 24


def _order(records: list[logging.LogRecord]) -> list[str]:
    """The build, the ARM and the torque commands, in the order the logs saw them."""
    events = []
    for record in records:
        message = record.getMessage()
        if message.startswith("built the law"):
            events.append("built")
        elif re.search(r": sent (Arm|TorqueCmd) seq", message):
            events.append(message.split(": sent ")[1].split()[0])
    return events


@pytest.mark.integration
@pytest.mark.parametrize("entry", ["run_hil", "lockstep_check"])
def test_everything_is_built_before_arm(tmp_path, caplog, entry):
    path = scenario_file(tmp_path, period_s=0.01, duration_s=0.1)
    scenario = load_scenario(path)
    caplog.set_level(logging.DEBUG, logger="wmr_opt.deploy")
    if entry == "run_hil":
        result = run_hil(scenario, None, scenario_path=str(path), lockstep=True)
        assert result.passed
    else:
        lockstep_check(scenario, str(path), gain_set_hash(scenario.controller_parameters()))
    events = _order(caplog.records)
    # the law and the reference table first, then ARM, then at once the first command
    assert events[:3] == ["built", "Arm", "TorqueCmd"], events[:5]
    assert events.count("built") == 1 and events.count("TorqueCmd") == 10
