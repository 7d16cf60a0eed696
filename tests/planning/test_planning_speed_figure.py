"""The speed bounds of the optimal profile and the speed/torque figure of ``wmr-opt plan``."""

import math

import numpy as np
import pytest
from click.testing import CliRunner

from wmr_opt.cli import cli
from wmr_opt.model.params import PlantBatch, RobotParams
from wmr_opt.planning.timing import optimal_trajectory, speed_bounds, torque_envelope
from wmr_opt.planning.topp import TimingLimits
from wmr_opt.trajectory import ArcLengthPath

MAP = """
bounds = [0, 0, 3, 2]
start = [0.3, 0.3]
goal = [2.7, 1.7]
robot_radius_m = 0.12
obstacles = [[[0.8, 0.3], [1.2, 0.3], [1.2, 1.3], [0.8, 1.3]],
             [[1.8, 0.7], [2.2, 0.7], [2.2, 1.9], [1.8, 1.9]]]
"""


def _arc(radius, angle):
    th = np.linspace(0.0, angle, 400)
    return ArcLengthPath(radius * th, np.stack([radius * np.sin(th),
                                                radius * (1 - np.cos(th))], axis=1))


def test_speed_bounds_on_a_circle():
    robot = RobotParams()
    limits = TimingLimits(max_lateral_accel_mps2=0.1, wheel_speed_limit_radps=5.0)
    s = np.linspace(0.2, 0.8, 7)
    b = speed_bounds(_arc(0.5, 2.0), s, limits, PlantBatch.single(robot))
    assert np.allclose(b["speed_limit_mps"], limits.max_speed_mps)
    assert np.allclose(b["lateral_mps"], math.sqrt(0.1 * 0.5), rtol=1e-4)
    outer = 5.0 * robot.wheel_radius_m / (1.0 + robot.half_track_m / 0.5)
    assert np.allclose(b["wheel_speed_mps"], outer, rtol=1e-4)


def test_torque_envelope_holds_the_nominal_plant():
    path = _arc(0.5, 2.0)
    nominal = PlantBatch.single(RobotParams())
    traj = optimal_trajectory(path, TimingLimits(max_jerk_mps3=0.0), nominal,
                              grid_points=80)[0]
    t = np.linspace(0.0, traj.duration_s, 50)
    low, high = torque_envelope(traj, t, nominal)
    assert low.shape == (50, 2) and np.array_equal(low, high)
    assert np.max(np.abs(high)) <= 0.7 * 20.0 * (1 + 1e-6)
    assert np.max(np.abs(high)) > 0.0


@pytest.mark.parametrize("method", ["optimal", "cruise"])
def test_plot_writes_the_speed_figure_only_for_optimal_timing(tmp_path, method):
    path = tmp_path / "map.toml"
    path.write_text(MAP)
    out = tmp_path / "figs" / "plan.png"
    res = CliRunner().invoke(cli, ["plan", str(path), "--timing", method, "--plot", str(out),
                                   "--grid-points", "120", "--max-jerk-mps3", "0"])
    assert res.exit_code == 0, res.output
    speed = tmp_path / "figs" / "plan_speed.png"
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    if method == "optimal":
        assert speed.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"figure: {speed}" in res.output
    else:
        assert not speed.exists()
