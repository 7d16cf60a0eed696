"""Hardware in the loop against the emulator, compared with the pure simulation."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from wmr_opt.cli import cli
from wmr_opt.deploy.hil import check_period
from wmr_opt.deploy.hil_metrics import series_metrics
from wmr_opt.deploy.odometry import EncoderOdometry
from wmr_opt.errors import ConfigError
from wmr_opt.model.params import RobotParams
from wmr_opt.sim.metrics import METRIC_NAMES
from wmr_opt.sim.scenario import load_scenario

PAPER = Path(__file__).resolve().parents[2] / "studies" / "paper.toml"


def _scenario_file(tmp_path: Path, period_s: float = 0.01, duration_s: float = 2.0) -> Path:
    text = PAPER.read_text()
    for old, new in (("control_period_s = 0.001", f"control_period_s = {period_s}"),
                     ("duration_s = 20.0", f"duration_s = {duration_s}"),
                     ("rms_after_s = 5.0", "rms_after_s = 1.0"),
                     ("boundary_layer = [0.0, 0.0]", "boundary_layer = [0.05, 0.05]")):
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "hil.toml"
    path.write_text(text)
    return path


def test_series_metrics_reproduce_the_simulators(tmp_path):
    scenario = load_scenario(_scenario_file(tmp_path))
    result = scenario.run(record=True, backend="numpy")
    ch = result.trace.channels
    series = {"t_s": result.trace.t_s, "error_m": ch["error_m"][:, 0],
              "tau1_Nm": ch["tau1_Nm"][:, 0], "tau2_Nm": ch["tau2_Nm"][:, 0],
              "s1": ch["s1_mps"][:, 0], "s2": ch["s2_radps"][:, 0],
              "p_norm_mps": ch["p_norm_mps"][:, 0], "saturated": np.zeros(result.trace.t_s.size)}
    mine = series_metrics(series, scenario.controller.control_period_s,
                          scenario.simulation.rms_after_s)
    for name in METRIC_NAMES:
        np.testing.assert_allclose(mine[name], result.metrics[name], rtol=1e-9, err_msg=name)


def test_odometry_arc_and_rates():
    robot = RobotParams()
    odo = EncoderOdometry(robot, (0, 0, 0, 0, 0), counts_per_rev=65536)
    odo.update(0, 0, 0.0, (0, 0))
    per_m = 65536 / (2 * math.pi * robot.wheel_radius_m)
    state = odo.update(round(0.01 * per_m), round(0.01 * per_m), 0.01, (0.0, 0.0))
    assert state[0] == pytest.approx(0.01, abs=2e-5) and state[1] == 0.0
    assert state[3] == pytest.approx(1.0, abs=2e-3) and state[4] == 0.0


def test_period_too_short_for_the_link(tmp_path):
    scenario = load_scenario(_scenario_file(tmp_path, period_s=0.002))
    with pytest.raises(ConfigError, match="control_period_s: 2 ms is too short") as err:
        check_period(scenario, 115200)
    assert str(err.value).endswith("give the scenario a controller.control_period_s of at "
                                   "least 5 ms (no baud rate up to 921600 carries 2 ms)")


@pytest.mark.integration
def test_hil_against_pure_simulation(tmp_path):
    path = _scenario_file(tmp_path)
    done = CliRunner().invoke(cli, ["deploy", "hil", str(path), "--lockstep", "--json"])
    assert done.exit_code == 0, done.output
    hil = json.loads(done.stdout)
    sim = json.loads(CliRunner().invoke(cli, ["simulate", str(path), "--json",
                                              "--backend", "numpy"]).stdout)
    assert set(hil) == set(sim) | {"link", "passed", "failure", "failure_message",
                                   "stopped_at_s"}
    assert hil["passed"] is True and hil["failure"] is hil["stopped_at_s"] is None
    assert set(hil["metrics"]) == set(sim["metrics"])
    assert set(hil["link"]) == {"rtt_p50_ms", "rtt_p99_ms", "bad_frames", "lost_frames",
                                "watchdog_trips", "torque_commands", "max_lost"}
    assert hil["link"]["torque_commands"] == 200 and hil["link"]["max_lost"] == 0
    assert hil["link"]["watchdog_trips"] == 0 and hil["link"]["bad_frames"] == 0
    h, s = hil["metrics"], sim["metrics"]
    assert h["diverged"] == s["diverged"] == [False]
    # the same loop through encoders, a one-period prediction and a real-time link:
    # the tracking agrees with the simulation to a few millimetres
    assert abs(h["rms_error_m"][0] - s["rms_error_m"][0]) < 5e-3
    assert abs(h["final_error_m"][0] - s["final_error_m"][0]) < 5e-3
    assert abs(h["t_settle_1cm_s"][0] - s["t_settle_1cm_s"][0]) < 0.15


def test_lockstep_needs_the_emulator_and_whole_milliseconds(tmp_path):
    import dataclasses

    from wmr_opt.deploy.hil import run_hil
    from wmr_opt.errors import ConfigError

    scenario = load_scenario(_scenario_file(tmp_path))
    with pytest.raises(ConfigError, match="cannot be used with --port"):
        run_hil(scenario, port="/dev/null", lockstep=True)
    odd = dataclasses.replace(scenario, controller=dataclasses.replace(
        scenario.controller, control_period_s=0.0125))
    with pytest.raises(ConfigError, match="whole milliseconds"):
        run_hil(odd, lockstep=True)
