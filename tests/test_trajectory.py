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
    # Central differences err by h^2 f'''/6 (< 1e-9 of the scale for the closed forms, which
    # meet it to 4e-10); the waypoint spline's jerk jumps at knots, which costs O(h) there
    # (measured 5e-6). The bound holds at every time, not only at 99 % of them.
    bound = 2e-5 if isinstance(traj, WaypointTrajectory) else 1e-8
    for name in ("x", "y"):
        a0, ap, am = getattr(r0, name), getattr(rp, name), getattr(rm, name)
        for k in range(3):
            fd = (ap[k] - am[k]) / (2 * h)
            scale = max(1e-3, np.max(np.abs(a0[k + 1])))
            err = np.abs(fd - a0[k + 1]) / scale
            assert np.max(err) < bound, (name, k, np.max(err))
    # heading rate is the derivative of the heading (unwrapped)
    fd = np.angle(np.exp(1j * (rp.phi[0] - rm.phi[0]))) / (2 * h)
    assert np.max(np.abs(fd - r0.phi[1])) < bound


def _at(traj, t):
    r = traj.evaluate(np.array([t]))
    return r.x[:, 0], r.y[:, 0], r.phi[:2, 0]


def test_circle_values_by_hand():
    # centre (0.3, 0.9), R = 0.5, v = 0.1: omega = v / R = 0.2 rad/s, angle a = -pi/2 + 0.2 t;
    # x = cx + R cos a, x' = -R w sin a, x'' = -R w^2 cos a, x(3) = R w^3 sin a (y likewise)
    c = TRAJECTORIES[0]
    x, y, phi = _at(c, 0.0)
    assert x == pytest.approx([0.3, 0.1, 0.0, -0.004], abs=1e-15)
    assert y == pytest.approx([0.4, 0.0, 0.02, 0.0], abs=1e-15)
    assert phi == pytest.approx([0.0, 0.2], abs=1e-15)
    # t = 5 s: a = 1 - pi/2, so sin a = -cos 1, cos a = sin 1
    s1, c1 = math.sin(1.0), math.cos(1.0)
    x, y, phi = _at(c, 5.0)
    assert x == pytest.approx([0.3 + 0.5 * s1, 0.1 * c1, -0.02 * s1, -0.004 * c1], abs=1e-15)
    assert y == pytest.approx([0.9 - 0.5 * c1, 0.1 * s1, 0.02 * c1, -0.004 * s1], abs=1e-15)
    assert phi == pytest.approx([1.0, 0.2], abs=1e-14)
    # t = 20 s: heading 4 rad, wrapped into (-pi, pi]
    assert _at(c, 20.0)[2][0] == pytest.approx(4.0 - 2 * math.pi, abs=1e-14)
    assert np.allclose(c.evaluate(np.linspace(0, 20, 11)).speed_mps, 0.1, rtol=0, atol=1e-15)
    # clockwise: the same start point, moving in -x, turning at -0.2 rad/s
    cw = CircleTrajectory((0.3, 0.9), 0.5, 0.1, -math.pi / 2, 20.0, clockwise=True)
    x, y, phi = _at(cw, 0.0)
    assert x[:2] == pytest.approx([0.3, -0.1], abs=1e-15) and y[2] == pytest.approx(0.02)
    assert abs(phi[0]) == pytest.approx(math.pi, abs=1e-14) and phi[1] == pytest.approx(-0.2)


def test_line_and_figure_eight_values_by_hand():
    x, y, phi = _at(TRAJECTORIES[1], 4.0)  # from (0, 0) at 0.3 rad, 0.1 m/s
    assert x == pytest.approx([0.4 * math.cos(0.3), 0.1 * math.cos(0.3), 0, 0], abs=1e-15)
    assert y == pytest.approx([0.4 * math.sin(0.3), 0.1 * math.sin(0.3), 0, 0], abs=1e-15)
    assert phi == pytest.approx([0.3, 0.0], abs=1e-15)
    # x = A sin(W t), y = A/2 sin(2 W t), A = 0.5, W = 2 pi / 40; at t = 5 s, W t = pi / 4:
    # y' = 0 and y'' = -2 A W^2, so the heading is 0 and its rate y'' / x' = -2 sqrt(2) W
    w8 = 2 * math.pi / 40
    x, y, phi = _at(TRAJECTORIES[2], 5.0)
    r2 = math.sqrt(0.5)
    assert x == pytest.approx([0.5 * r2, 0.5 * w8 * r2, -0.5 * w8**2 * r2, -0.5 * w8**3 * r2],
                              abs=1e-15)
    assert y == pytest.approx([0.25, 0.0, -2 * 0.5 * w8**2, 0.0], abs=1e-15)
    assert phi == pytest.approx([0.0, -2 * math.sqrt(2) * w8], abs=1e-14)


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
