"""The deploy workflow as documented: an emulated board that serves a tuned config's gains,
refusals that say what to do, and the tuned configs the project writes."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from click.testing import CliRunner

from wmr_opt.cli import cli
from wmr_opt.config import table_values
from wmr_opt.control.tuned import tuned_document, write_tuned
from wmr_opt.deploy.emulator import emulator_process, gain_set_hash, tuned_gain_hash
from wmr_opt.deploy.hil import check_period
from wmr_opt.errors import ConfigError
from wmr_opt.sim.scenario import load_scenario, with_tuned_controller

PAPER = Path(__file__).resolve().parents[2] / "studies" / "paper.toml"

#: The camera loop of the main job (studies/paper.toml's [run.simulate.camera.*]).
CAMERA_TABLES = """
[measurement]
camera_rate_hz = 30.0
latency_s = 0.06
position_noise_mm = 1.45
heading_noise_deg = 1.0
encoder_counts_per_rev = 2000

[estimator]
kind = "ekf"
predict = true
"""


def _scenario(tmp_path: Path, period_s: float = 0.005, duration_s: float = 0.5,
              camera: bool = False, name: str = "s.toml", mass: float | None = None) -> Path:
    text = PAPER.read_text()
    for old, new in (("control_period_s = 0.001", f"control_period_s = {period_s}"),
                     ("duration_s = 20.0", f"duration_s = {duration_s}"),
                     ("rms_after_s = 5.0", "rms_after_s = 0.2"),
                     ("boundary_layer = [0.0, 0.0]", "boundary_layer = [0.05, 0.05]")):
        assert old in text, old
        text = text.replace(old, new, 1)
    if mass is not None:
        assert "mass = 0.2" in text
        text = text.replace("mass = 0.2", f"mass = {mass}", 1)
    if camera:
        text = text.replace("\n[run]\n", CAMERA_TABLES + "\n[run]\n", 1)
    path = tmp_path / name
    path.write_text(text)
    return path


def _tuned(tmp_path: Path, scenario_path: Path, period_s: float = 0.005,
           loop_of: Path | None = None, name: str = "tuned.toml", **measurement) -> Path:
    """A verified tuned config of the scenario's gains, verified in the loop of ``loop_of``
    (a scenario; default the ideal loop), with ``measurement`` keys changed in it."""
    scenario = load_scenario(scenario_path)
    controller = dataclasses.replace(scenario.controller, control_period_s=period_s)
    loop = load_scenario(loop_of).measurement_record() if loop_of else {"model": "ideal"}
    for key, value in measurement.items():
        loop["tables"]["measurement"][key] = value
    verification = {"passed": True, "reasons": [],
                    "verified_under": {"control_period_s": period_s,
                                       "uncertainty": table_values(scenario.uncertainty),
                                       "measurement": loop}}
    doc = tuned_document(controller, scenario.nominal, scenario.uncertainty, verification,
                         {"study": "test"})
    path = tmp_path / name
    write_tuned(path, doc)
    return path


@contextlib.contextmanager
def _emulate(*args: str) -> Iterator[tuple[str, str]]:
    """``wmr-opt deploy emulate ARGS`` in its own process; (its pty, its stderr line)."""
    proc = subprocess.Popen([sys.executable, "-m", "wmr_opt", "deploy", "emulate", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        port = proc.stdout.readline().strip()
        said = proc.stderr.readline().strip()
        assert port.startswith("/dev/"), (port, said, proc.stderr.read())
        yield port, said
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=10)
        proc.stdout.close()
        proc.stderr.close()


def _error(done) -> str:
    assert done.exit_code == 2, done.output
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("wmr-opt: error: "), done.stderr
    return lines[0]


@pytest.mark.integration
def test_emulate_serves_the_controllers_gains_and_hil_arms(tmp_path):
    scenario = _scenario(tmp_path)
    tuned = _tuned(tmp_path, scenario)
    expected = tuned_gain_hash(tuned)
    with_tuned = with_tuned_controller(load_scenario(scenario), tuned)
    assert expected == gain_set_hash(with_tuned.controller_parameters())  # what hil runs
    with _emulate("--scenario", str(scenario), "--controller", str(tuned)) as (port, said):
        assert said == f"emulated board serves gain hash 0x{expected:08X} (the controller's)"
        ping = CliRunner().invoke(cli, ["deploy", "ping", "--port", port, "--json"])
        assert json.loads(ping.stdout)["gain_hash"] == expected
        done = CliRunner().invoke(cli, ["deploy", "hil", str(scenario), "--port", port,
                                        "--controller", str(tuned), "--json",
                                        "--max-lost", "100%"])
    result = json.loads(done.stdout)
    assert "error" not in result, result
    assert result["link"]["torque_commands"] > 0  # the board armed and took commands


@pytest.mark.integration
def test_a_board_with_other_gains_is_refused_with_what_to_do(tmp_path):
    scenario = _scenario(tmp_path)
    tuned = _tuned(tmp_path, scenario)
    expected = tuned_gain_hash(tuned)
    with emulator_process() as port:  # no --scenario, no --controller: gain hash 0
        done = CliRunner().invoke(cli, ["deploy", "hil", str(scenario), "--port", port,
                                        "--controller", str(tuned)])
        line = _error(done)
        assert (f"refusing to arm: the board serves gain hash 0x00000000 (what 'wmr-opt "
                f"deploy emulate' serves without --scenario or --controller) but the "
                f"controller's ({tuned}) is 0x{expected:08X}: start the emulator with "
                f"'wmr-opt deploy emulate --scenario {scenario} --controller {tuned}', or "
                f"flash the wmr_gains.h of 'wmr-opt deploy export {tuned} --out DIR'") in line
        done = CliRunner().invoke(cli, ["deploy", "hil", str(scenario), "--port", port])
        ours = gain_set_hash(load_scenario(scenario).controller_parameters())
        assert (f"but the scenario's ({scenario}) is 0x{ours:08X}: start the emulator with "
                f"'wmr-opt deploy emulate --scenario {scenario}'") in _error(done)


def test_the_main_jobs_camera_config_is_refused_by_name(tmp_path):
    scenario = _scenario(tmp_path)  # the ideal loop
    tuned = _tuned(tmp_path, scenario, loop_of=_scenario(tmp_path, camera=True, name="c.toml"))
    line = _error(CliRunner().invoke(cli, ["simulate", str(scenario), "--controller",
                                           str(tuned)]))
    assert "{" not in line  # no raw tables
    assert ("verified in the camera loop, but the scenario runs the ideal loop: "
            "measurement.camera_rate_hz = 30 in the verification, 0 in the scenario; "
            'estimator.kind = "ekf" in the verification, "ideal" in the scenario (and 5 more: '
            "measurement.latency_s, measurement.position_noise_mm, "
            "measurement.heading_noise_deg, measurement.encoder_counts_per_rev, "
            "estimator.predict); give the scenario the verified [measurement] and "
            "[estimator] values") in line
    assert line.endswith("or pass --other-loop (old name --other-box) to run it in the "
                         "scenario's loop anyway")
    line = _error(CliRunner().invoke(cli, ["deploy", "hil", str(scenario), "--controller",
                                           str(tuned), "--lockstep"]))
    assert line.endswith(f"{tuned}: verified in the camera loop, but deploy hil runs the "
                         "ideal loop with encoder feedback: measurement.camera_rate_hz = 30 "
                         "in the verification, 0 in deploy hil's encoder loop; HIL has no "
                         "camera: pass --other-loop (old name --other-box) to run it in the "
                         "encoder loop anyway")


def test_one_key_of_the_camera_loop_differs(tmp_path):
    camera = _scenario(tmp_path, camera=True)
    tuned = _tuned(tmp_path, camera, loop_of=camera, latency_s=0.05)
    line = _error(CliRunner().invoke(cli, ["simulate", str(camera), "--controller",
                                           str(tuned)]))
    assert ("verified in the camera loop, but the scenario runs the camera loop: "
            "measurement.latency_s = 0.05 in the verification, 0.06 in the scenario; give "
            "the scenario") in line and "more" not in line


def test_another_box_is_refused_by_name(tmp_path):
    tuned = _tuned(tmp_path, _scenario(tmp_path))
    other = _scenario(tmp_path, mass=0.1, name="other.toml")
    line = _error(CliRunner().invoke(cli, ["simulate", str(other), "--controller",
                                           str(tuned)]))
    assert ("verified under another uncertainty box than the scenario's: uncertainty.mass "
            "= 0.2 in the verification, 0.1 in the scenario; write the verified values into "
            "the scenario's [uncertainty], or pass --other-box") in line


@pytest.mark.parametrize("flag", ["--other-loop", "--other-box"])
def test_other_loop_and_its_old_name_accept_it(tmp_path, flag):
    scenario = _scenario(tmp_path, duration_s=0.2)
    tuned = _tuned(tmp_path, scenario, loop_of=_scenario(tmp_path, camera=True, name="c.toml"))
    done = CliRunner().invoke(cli, ["simulate", str(scenario), "--controller", str(tuned),
                                    flag, "--json"])
    assert done.exit_code == 0, done.output
    assert json.loads(done.stdout)["warning"] == f"controller {tuned} used with --other-loop"


def test_a_tuned_period_the_link_cannot_carry_says_what_to_do(tmp_path):
    scenario = _scenario(tmp_path)
    tuned = _tuned(tmp_path, scenario, period_s=0.001)
    line = _error(CliRunner().invoke(cli, ["deploy", "hil", str(scenario), "--controller",
                                           str(tuned), "--lockstep"]))
    assert (f"controller.control_period_s: 1 ms (of {tuned}) is too short for hardware in the "
            f"loop at 115200 baud (one cycle takes 2.865 ms on the wire; expected >= 4.9 ms): "
            f"use a controller tuned at a control period of at least 5 ms") in line
    assert "OUT/deploy/hil_scenario.toml" in line
    assert line.endswith("(no baud rate up to 921600 carries 1 ms)")


def test_a_faster_baud_is_named_when_it_would_carry_the_period(tmp_path):
    scenario = load_scenario(_scenario(tmp_path, period_s=0.003))
    with pytest.raises(ConfigError, match=r"or --baud 460800, if the board's UART runs at it"):
        check_period(scenario, 115200, "t.toml")
    assert check_period(scenario, 460800) == 0.003


def test_emulate_refuses_a_file_that_is_not_a_tuned_config(tmp_path):
    scenario = _scenario(tmp_path)
    done = CliRunner().invoke(cli, ["deploy", "emulate", "--controller", str(scenario)])
    assert "hash: required key is missing (not a tuned config?)" in _error(done)
