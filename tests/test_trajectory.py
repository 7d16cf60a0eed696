import math

import numpy as np
import pytest

from wmr_opt.errors import ConfigError
from wmr_opt.trajectory import (
    CircleTrajectory,
    FigureEightTrajectory,
    LineTrajectory,
    SpeedProfile,
    WaypointTrajectory,
)

TRAJECTORIES = [
    CircleTrajectory((0.3, 0.9), 0.5, 0.1, -math.pi / 2, 20.0),
    LineTrajectory((0.0, 0.0), 0.3, 0.1, 10.0),
    FigureEightTrajectory((0.0, 0.0), 0.5, 40.0, 20.0),
    WaypointTrajectory([[0, 0], [1, 0], [1, 1], [2, 1.5]], 0.1, 0.05),
]


@pytest.mark.parametrize("traj", TRAJECTORIES, ids=lambda t: type(t).__name__)
def test_derivatives_match_finite_differences(traj):
    t = np.linspace(0.5, traj.duration_s - 0.5, 4001)
    h = 1e-4
    r0, rp, rm = traj.evaluate(t), traj.evaluate(t + h), traj.evaluate(t - h)
    for name in ("x", "y"):
        a0, ap, am = getattr(r0, name), getattr(rp, name), getattr(rm, name)
        for k in range(3):
            fd = (ap[k] - am[k]) / (2 * h)
            scale = max(1e-3, np.max(np.abs(a0[k + 1])))
            # Cubic-spline-based jerk may jump at knots; compare away from jumps.
            err = np.abs(fd - a0[k + 1]) / scale
            assert np.quantile(err, 0.99) < 1e-4, (name, k)
    # heading rate is the derivative of the heading (unwrapped)
    fd = np.angle(np.exp(1j * (rp.phi[0] - rm.phi[0]))) / (2 * h)
    assert np.quantile(np.abs(fd - r0.phi[1]), 0.99) < 1e-4


def test_circle_heading_and_speed():
    c = TRAJECTORIES[0]
    r = c.evaluate(np.array([0.0]))
    assert r.x[0, 0] == pytest.approx(0.3)
    assert r.y[0, 0] == pytest.approx(0.4)
    assert r.phi[0, 0] == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(c.evaluate(np.linspace(0, 20, 11)).speed_mps, 0.1)


def test_end_is_held():
    w = TRAJECTORIES[3]
    r = w.evaluate(np.array([w.duration_s, w.duration_s + 5.0]))
    assert r.x[0, 1] == pytest.approx(2.0) and r.y[0, 1] == pytest.approx(1.5)
    assert np.all(r.x[1:, 1] == 0) and np.all(r.y[1:, 1] == 0)


def test_waypoints_duplicates_no_nan_and_length():
    w = WaypointTrajectory([[0, 0], [0, 0], [1, 0], [1, 0], [2, 0]], 0.1)
    r = w.evaluate(np.linspace(0, w.duration_s, 1001))
    assert np.all(np.isfinite(r.x)) and np.all(np.isfinite(r.phi))
    assert w.path.length_m == pytest.approx(2.0, rel=1e-9)
    assert w.duration_s == pytest.approx(20.0, rel=1e-9)


def test_speed_profile_ramps_are_smooth_and_end_at_length():
    p = SpeedProfile(1.0, 0.1, 2.0)
    t = np.linspace(0, p.duration_s, 20001)
    s = p.evaluate(t)
    assert s[0, 0] == 0 and s[0, -1] == pytest.approx(1.0)
    assert s[1, 0] == 0 and s[1, -1] == pytest.approx(0.0, abs=1e-12)
    assert np.max(np.abs(s[2])) == pytest.approx(1.875 * 0.1 / 2.0, rel=1e-3)
    assert np.all(np.diff(s[0]) >= 0)


def test_bad_values_name_the_key():
    with pytest.raises(ConfigError, match="radius_m"):
        CircleTrajectory(radius_m=0.0)
    with pytest.raises(ConfigError, match="speed_mps"):
        WaypointTrajectory([[0, 0], [1, 1]], speed_mps=-1.0)
    with pytest.raises(ConfigError, match="points_m"):
        WaypointTrajectory([[0, 0], [0, 0]], speed_mps=1.0)
