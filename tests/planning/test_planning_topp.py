import math

import numpy as np
import pytest

from wmr_opt.errors import ConfigError
from wmr_opt.model.params import PlantBatch, RobotParams, UncertaintyBox
from wmr_opt.planning.timing import (
    optimal_trajectory,
    sample_profile,
    time_path,
    timing_plants,
)
from wmr_opt.planning.topp import TimingLimits, solve_grid
from wmr_opt.planning.topp_model import path_geometry, path_speed_accel, wheel_torques
from wmr_opt.trajectory import ArcLengthPath


def line_path(length):
    s = np.linspace(0.0, length, 101)
    return ArcLengthPath(s, np.stack([s, np.zeros_like(s)], axis=1))


def arc_path(radius, angle):
    th = np.linspace(0.0, angle, 301)
    pts = np.stack([radius * np.sin(th), radius - radius * np.cos(th)], axis=1)
    return ArcLengthPath(radius * th, pts)


def s_curve():
    return ArcLengthPath.through_waypoints(np.array([[0, 0], [0.4, 0.25], [0.8, -0.1],
                                                     [1.2, 0.2]]))


NOMINAL = PlantBatch.single(RobotParams())


@pytest.mark.parametrize(("length", "accel", "expected"), [
    (1.0, 0.05, 1.0 / 0.1 + 0.1 / 0.05),  # trapezoid: cruise at 0.1 m/s
    (0.3, 0.02, 2.0 * math.sqrt(0.3 / 0.02)),  # triangle: peak sqrt(a L) < 0.1 m/s
])
def test_straight_line_is_bang_bang(length, accel, expected):
    limits = TimingLimits(max_speed_mps=0.1, max_accel_mps2=accel, max_jerk_mps3=0.0)
    traj, report = optimal_trajectory(line_path(length), limits, NOMINAL, 400)
    assert report.method == "optimal" and report.grid_points == 400
    assert abs(traj.duration_s - expected) <= 0.005 * expected
    assert abs(report.grid_duration_s - expected) <= 0.001 * expected
    assert report.binding["tangential_accel"][0][0] < 0.01 * length
    cruises = length > 0.1**2 / accel  # long enough to reach the speed limit
    assert bool(report.binding["speed"]) == cruises
    # the promise, exactly: the grid rows hold in floating point (topp.fit_to_rows) and
    # the smoothed speed and acceleration are averages of the grid's (topp_profile)
    prof = traj.profile.evaluate(np.linspace(0.0, traj.duration_s, 4001))
    assert prof[1].max() <= 0.1 and np.abs(prof[2]).max() <= accel


def test_lateral_limit_binds_on_an_arc():
    radius, a_lat = 0.5, 0.002
    limits = TimingLimits(max_lateral_accel_mps2=a_lat, max_jerk_mps3=0.0)
    traj, report = optimal_trajectory(arc_path(radius, math.pi), limits, NOMINAL, 300)
    v_lat = math.sqrt(a_lat * radius)  # 0.0316 m/s < max speed
    length = radius * math.pi
    mid = traj.profile.evaluate(np.linspace(0.3, 0.7, 101) * traj.duration_s)
    assert np.all(np.abs(mid[1] - v_lat) <= 1e-3 * v_lat)
    (start, end), = report.binding["lateral_accel"]
    assert start < 0.05 * length and end > 0.95 * length
    prof = traj.profile.evaluate(np.linspace(0.0, traj.duration_s, 4001))
    geom = path_geometry(traj.path, prof[0])
    speed, _ = path_speed_accel(geom, prof[2], prof[1] ** 2)
    assert np.max(np.abs(geom.curvature_per_m) * speed**2) <= a_lat


@pytest.fixture(scope="module")
def robust():
    limits = TimingLimits(max_speed_mps=1.0, max_accel_mps2=2.0, max_lateral_accel_mps2=5.0,
                          wheel_speed_limit_radps=20.0, wheel_torque_limit_Nm=1.5,
                          torque_reserve=0.3, max_jerk_mps3=0.0)
    plants = timing_plants()
    traj, report = optimal_trajectory(s_curve(), limits, plants, 300)
    return traj, report, limits, plants


def test_robust_torques_within_limit_at_every_vertex(robust):
    traj, report, limits, plants = robust
    assert len(plants) == 64 and report.robust_plants == 64
    assert report.binding["wheel_torque"], "the torque limit should bind here"
    prof = traj.profile.evaluate(np.linspace(0.0, traj.duration_s, 20001))
    tau = wheel_torques(path_geometry(traj.path, prof[0]), prof[2], prof[1] ** 2, plants)
    usable = (1 - limits.torque_reserve) * limits.wheel_torque_limit_Nm
    assert np.abs(tau).max() <= usable
    assert np.abs(tau).max() >= 0.95 * usable  # it is used, not wasted
    # the nominal plant alone may go faster
    nominal, _ = optimal_trajectory(s_curve(), limits, NOMINAL, 300)
    assert nominal.duration_s < traj.duration_s


def test_wheel_torques_match_the_dynamics(robust):
    # tau from the affine form against u = beta (dv/dt, dw/dt) - d from the trajectory
    traj, _, _, plants = robust
    t = np.linspace(1.0, traj.duration_s - 1.0, 50)
    prof = traj.profile.evaluate(t)
    robot = RobotParams()
    tau = wheel_torques(path_geometry(traj.path, prof[0]), prof[2], prof[1] ** 2, NOMINAL)[0]
    ref = traj.evaluate(t)
    # robot speed v = |dP/dt| and its derivative; yaw acceleration from the heading
    v = np.hypot(ref.x[1], ref.y[1])
    v_dot = (ref.x[1] * ref.x[2] + ref.y[1] * ref.y[2]) / v
    u1, u2 = robot.beta1 * v_dot, robot.beta2 * ref.phi[2]
    np.testing.assert_allclose(tau[:, 0], 0.5 * (u1 + u2), rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(tau[:, 1], 0.5 * (u1 - u2), rtol=1e-4, atol=1e-6)
    assert plants.disturbance_Nm.shape == (64, 2)


@pytest.fixture(scope="module")
def jerky():
    limits = TimingLimits(max_jerk_mps3=0.05)
    return optimal_trajectory(s_curve(), limits, timing_plants(), 250), limits


def test_jerk_bound_holds_numerically(jerky):
    (traj, report), limits = jerky
    t = np.linspace(0.0, traj.duration_s, 40001)
    prof = traj.profile.evaluate(t)
    assert np.abs(prof[3]).max() <= limits.max_jerk_mps3
    # central differences of the sampled acceleration: their own error, O(dt^2 s'''')
    fd = np.gradient(prof[2], t)
    assert np.abs(fd).max() <= limits.max_jerk_mps3 * (1 + 1e-3)
    assert np.abs(prof[2]).max() <= limits.max_accel_mps2
    unbounded, _ = optimal_trajectory(s_curve(), TimingLimits(max_jerk_mps3=0.0),
                                      timing_plants(), 250)
    jerk_free = unbounded.profile.evaluate(np.linspace(0, unbounded.duration_s, 40001))
    assert np.abs(jerk_free[3]).max() > 5 * limits.max_jerk_mps3
    assert unbounded.duration_s < traj.duration_s


def test_profile_is_rest_to_rest(jerky):
    (traj, _), _ = jerky
    ends = traj.profile.evaluate(np.array([0.0, traj.duration_s]))
    assert ends[0, 0] == 0.0 and ends[0, 1] == traj.path.length_m
    assert np.all(np.abs(ends[1:4]) <= 1e-12)
    ref = traj.evaluate(np.array([-1.0, 0.0, traj.duration_s, traj.duration_s + 1]))
    for k in (1, 2, 3):
        assert np.all(np.abs(ref.x[k]) <= 1e-12) and np.all(np.abs(ref.y[k]) <= 1e-12)
    start = traj.path.evaluate(np.array([0.0]))[0, 0]
    np.testing.assert_allclose([ref.x[0, 0], ref.y[0, 0]], start, atol=1e-12)


def test_derivatives_are_continuous_to_third_order(jerky):
    (traj, _), _ = jerky
    t = np.linspace(0.0, traj.duration_s, 30001)
    h = 1e-5
    ref = traj.evaluate(t)
    plus, minus = traj.evaluate(t + h), traj.evaluate(t - h)
    inner = (t > h) & (t < traj.duration_s - h)
    for k in range(3):
        for comp in ("x", "y"):
            d = getattr(ref, comp)
            fd = (getattr(plus, comp)[k] - getattr(minus, comp)[k]) / (2 * h)
            scale = np.abs(d[k + 1]).max()
            assert np.abs(fd - d[k + 1])[inner].max() <= 1e-4 * scale + 1e-9, (comp, k)
    # no jumps: the third derivative changes by O(dt) between close samples
    for comp in ("x", "y"):
        d3 = getattr(ref, comp)[3]
        coarse = np.abs(np.diff(d3[::10])).max()
        fine = np.abs(np.diff(d3)).max()
        assert fine <= 0.2 * coarse, comp
    phi2 = ref.phi[2]
    assert np.abs(np.diff(phi2)).max() <= 0.2 * np.abs(np.diff(phi2[::10])).max()


def test_torque_limit_below_disturbance_is_a_config_error():
    limits = TimingLimits(wheel_torque_limit_Nm=0.6, torque_reserve=0.3)
    plants = timing_plants(box=UncertaintyBox(d_max_Nm=(0.5, 0.5)))
    with pytest.raises(ConfigError, match="wheel_torque_limit_Nm.*disturbance"):
        solve_grid(line_path(1.0), plants, limits, 50)
    # the nominal plant has no disturbance, so the same limit is feasible
    grid = solve_grid(line_path(1.0), NOMINAL, limits, 50)
    assert grid.duration_s > 0


@pytest.mark.parametrize(("key", "value"), [("max_speed_mps", 0.0), ("torque_reserve", 1.0),
                                            ("max_jerk_mps3", -1.0),
                                            ("wheel_torque_limit_Nm", math.nan)])
def test_bad_limits_name_the_key(key, value):
    with pytest.raises(ConfigError, match=key):
        TimingLimits(**{key: value})


def test_cruise_method_is_unchanged_and_samples_have_torques():
    traj, report = time_path(line_path(1.0), "cruise", speed_mps=0.1, max_accel_mps2=0.05)
    assert report.method == "cruise" and report.solve_s == 0.0
    assert abs(traj.duration_s - (10.0 + 1.875 * 0.1 / 0.05)) < 1e-12
    samples = sample_profile(traj, 0.5)
    assert len(samples["wheel_torque_Nm"]) == len(samples["speed_mps"])
    # straight line: both wheels give beta1 a / 2
    tau = np.array(samples["wheel_torque_Nm"])
    np.testing.assert_allclose(tau[:, 0], tau[:, 1], atol=1e-12)
    np.testing.assert_allclose(tau[:, 0], 0.5 * RobotParams().beta1
                               * np.array(samples["accel_mps2"]), atol=1e-12)
    with pytest.raises(ConfigError, match="timing.method"):
        time_path(line_path(1.0), "fastest")


def line_arc_path(spacing=0.005):
    """A line into a quarter arc of radius 0.3 m: a curvature step, as the fillet repair."""
    line = np.arange(0.0, 0.5, spacing)
    radius = 0.3
    angle = np.arange(0.0, math.pi / 2, spacing / radius)
    pts = np.concatenate([np.stack([line, np.zeros_like(line)], axis=1),
                          np.stack([0.5 + radius * np.sin(angle),
                                    radius - radius * np.cos(angle)], axis=1)])
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    return ArcLengthPath(s, pts)


def test_curvature_step_is_repaired_locally():
    # at the joint dk/ds is steep: the smoothed profile would exceed the torque limit
    # there; local speed caps fix it instead of slowing the whole trajectory
    limits = TimingLimits(max_speed_mps=0.5, max_accel_mps2=1.0, max_lateral_accel_mps2=1.0,
                          wheel_torque_limit_Nm=2.0, max_jerk_mps3=0.0)
    plants = timing_plants()
    traj, report = optimal_trajectory(line_arc_path(), limits, plants, 300)
    assert report.binding["wheel_torque"] or report.binding["speed_cap"]
    assert report.time_scale <= 1.01
    prof = traj.profile.evaluate(np.linspace(0.0, traj.duration_s, 20001))
    tau = wheel_torques(path_geometry(traj.path, prof[0]), prof[2], prof[1] ** 2, plants)
    assert np.abs(tau).max() <= limits.usable_torque_Nm


def test_jerk_binding_is_reported(jerky):
    (traj, report), limits = jerky
    assert report.binding["jerk"], "a 0.05 m/s^3 bound binds at every start and stop"
    assert report.binding["jerk"][0][0] < 0.05 * traj.path.length_m
