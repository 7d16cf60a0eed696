"""The optimal profile keeps its limits by construction, not by the solver's tolerance.

* :func:`wmr_opt.planning.topp.fit_to_rows` scales a grid profile until every row holds
  in floating point (an interior-point optimum may exceed a row by its tolerance, 1e-8);
* :class:`wmr_opt.planning.topp_profile.SmoothProfile` evaluates the smoothed speed and
  acceleration as true averages of the grid's, so they stay within the grid's bounds up
  to :meth:`~wmr_opt.planning.topp_profile.SmoothProfile.rounding`, however long the path;
* :func:`wmr_opt.planning.topp_profile.fitted_time_scale` slows a profile within that
  rounding of a limit by a margin that covers it.
"""

import math

import numpy as np
import pytest

from wmr_opt.model.params import PlantBatch, RobotParams
from wmr_opt.planning.timing import (
    limit_ratios,
    optimal_trajectory,
    timing_plants,
)
from wmr_opt.planning.topp import (
    TimingLimits,
    _setup,
    box_jerk_pairs,
    fit_to_rows,
    grid_duration,
    node_times,
    row_ratios,
    solve_grid,
)
from wmr_opt.planning.topp_model import path_geometry, path_speed_accel, wheel_torques
from wmr_opt.planning.topp_profile import (
    ROUNDING_SCALE,
    SCALE_MARGIN,
    SmoothProfile,
    fitted_time_scale,
)
from wmr_opt.trajectory import ArcLengthPath

NOMINAL = PlantBatch.single(RobotParams())
#: Clarabel's stated primal feasibility tolerance (its default ``tol_feas``).
SOLVER_TOL = 1e-8


def _line(length):
    s = np.linspace(0.0, length, 101)
    return ArcLengthPath(s, np.stack([s, np.zeros_like(s)], axis=1))


def _s_curve():
    return ArcLengthPath.through_waypoints(np.array([[0, 0], [0.4, 0.25], [0.8, -0.1],
                                                     [1.2, 0.2]]))


def _worst(path, plants, limits, grid, pairs=None):
    prob = _setup(path, plants, limits, grid.s_m)
    return float(np.max(row_ratios(prob, limits, grid.b, grid.a, pairs))), prob


@pytest.mark.parametrize("case", ["triangle", "robust"])
def test_every_grid_row_holds_exactly_after_the_solve(case):
    # on today's releases the raw optimum of both exceeds a row (the triangle's
    # acceleration by 1.9e-9, the robust torques by 2.2e-8): fit_to_rows removes it
    if case == "triangle":
        path, plants = _line(0.3), NOMINAL
        limits = TimingLimits(max_speed_mps=0.1, max_accel_mps2=0.02, max_jerk_mps3=0.0)
    else:
        path, plants = _s_curve(), timing_plants()
        limits = TimingLimits(max_speed_mps=1.0, max_accel_mps2=2.0,
                              max_lateral_accel_mps2=5.0, wheel_speed_limit_radps=20.0,
                              wheel_torque_limit_Nm=1.5, max_jerk_mps3=0.0)
    grid = solve_grid(path, plants, limits, 300)
    worst, prob = _worst(path, plants, limits, grid)
    assert worst <= 1.0
    assert worst >= 1.0 - 1e-6  # a limit binds: nothing was given away
    # the rows of the report agree: the solution is exactly the fitted one
    np.testing.assert_array_equal(grid.a, np.diff(grid.b) / (2.0 * prob.ds))


def test_a_profile_over_its_rows_by_the_solver_tolerance_is_scaled_to_fit():
    path, plants = _s_curve(), timing_plants()
    limits = TimingLimits(max_speed_mps=1.0, max_accel_mps2=2.0, max_lateral_accel_mps2=5.0,
                          wheel_speed_limit_radps=20.0, wheel_torque_limit_Nm=1.5,
                          max_jerk_mps3=0.0)
    grid = solve_grid(path, plants, limits, 200)
    prob = _setup(path, plants, limits, grid.s_m)
    over = grid.b * (1.0 + 10 * SOLVER_TOL)  # what a looser solve may return
    assert np.max(row_ratios(prob, limits, over, np.diff(over) / (2.0 * prob.ds))) > 1.0
    fitted, a, excess = fit_to_rows(prob, limits, over)
    assert 0.0 < excess <= 10 * SOLVER_TOL * (1 + 1e-6)
    assert np.max(row_ratios(prob, limits, fitted, a)) <= 1.0
    assert fitted[0] == 0.0 and fitted[-1] == 0.0 and np.all(fitted <= over)
    # the time grows by about half the excess, far below 1e-6
    change = grid_duration(grid.s_m, fitted) / grid_duration(grid.s_m, over) - 1.0
    assert 0.0 < change <= 0.5 * excess * (1 + 1e-3)
    # a profile that fits is returned as it is
    same, _, none = fit_to_rows(prob, limits, fitted)
    assert same is fitted and none <= 0.0


def test_jerk_rows_are_fitted_too():
    path, plants = _s_curve(), NOMINAL
    limits = TimingLimits(max_jerk_mps3=0.05)
    grid = solve_grid(path, plants, limits, 150)
    prob = _setup(path, plants, limits, grid.s_m)
    pairs = (*box_jerk_pairs(node_times(grid.s_m, grid.b), grid.box_s), grid.box_s)
    assert np.max(row_ratios(prob, limits, grid.b, grid.a, pairs)) <= 1.0
    over = grid.b * (1.0 + SOLVER_TOL)
    fitted, a, _ = fit_to_rows(prob, limits, over, pairs)
    a_ext = np.concatenate([[0.0], a, [0.0]])
    pi, pj, width = pairs
    assert np.max(np.abs(a_ext[pj + 1] - a_ext[pi + 1])) <= limits.max_jerk_mps3 * width


def _cruise_profile(length, speed, accel, nodes):
    """A trapezoid ``s'^2`` on a grid, its plateau exactly at ``speed**2``."""
    s = np.linspace(0.0, length, nodes)
    b = np.minimum(speed**2, 2.0 * accel * np.minimum(s, length - s))
    return s, b


def test_smoothed_speed_and_accel_are_averages_on_a_long_path():
    # 30 m at 0.1 m/s: 300 s. A difference of global primitives (the former
    # evaluation) exceeds the plateau by ~1e-8 here; the window sums stay within rounding
    speed, accel = 0.1, 0.05
    s, b = _cruise_profile(30.0, speed, accel, 3001)
    prof = SmoothProfile(s, b, (0.01, 0.01))
    t = np.linspace(0.0, prof.duration_s, 60001)
    d = prof.evaluate(t)
    v_max = float(np.sqrt(b).max())
    a_max = float(np.max(np.abs(np.diff(np.sqrt(b)) / (2.0 * np.diff(s)
                                                     / (np.sqrt(b[:-1]) + np.sqrt(b[1:]))))))
    assert prof.rounding() < 1e-12
    assert d[1].max() <= v_max * (1.0 + prof.rounding())
    assert np.abs(d[2]).max() <= a_max * (1.0 + prof.rounding())
    assert d[1].min() >= 0.0 and d[0].min() >= 0.0 and d[0].max() <= 30.0
    # on the plateau the average is the plateau itself, to rounding
    plateau = d[1][(t > 10.0) & (t < prof.duration_s - 10.0)]
    assert np.all(np.abs(plateau - v_max) <= v_max * prof.rounding())


def test_smoothed_derivatives_agree_with_each_other():
    # the five derivatives come from separate sums: each must be the derivative of the
    # one before. Central differences away from a kink of the fourth derivative are
    # within (dt^2 / 6) |f'''| (Taylor; f''' of the speed is the fourth derivative, the
    # pieces of the acceleration and jerk are quadratic and linear) plus their rounding
    s, b = _cruise_profile(1.0, 0.1, 0.05, 201)
    prof = SmoothProfile(s, b, (0.03, 0.01))
    t = np.linspace(0.0, prof.duration_s, 200001)
    d = prof.evaluate(t)
    dt = t[1] - t[0]
    smooth = np.abs(d[4][2:] - d[4][:-2]) <= 1e-9 * np.abs(d[4]).max()  # no kink near
    assert smooth.mean() > 0.99
    for n in range(4):
        fd = (d[n][2:] - d[n][:-2]) / (2.0 * dt)
        scale = np.abs(d[n + 1]).max()
        rounding = 4.0 * np.finfo(float).eps * np.abs(d[n]).max() / dt
        taylor = dt**2 / 6.0 * (np.abs(d[n + 3]).max() if n + 3 <= 4 else 0.0)
        err = np.abs(fd - d[n + 1][1:-1])[smooth]
        assert err.max() <= 1e-9 * scale + taylor + rounding, n
    assert d[0][-1] == 1.0 and np.all(d[1:, -1] == 0.0) and np.all(d[:, 0] == 0.0)


def test_fitted_time_scale_in_each_regime():
    rounding = 1e-14
    assert fitted_time_scale(np.array([0.5, 0.9]), rounding) == 1.0
    # within the rounding margin of a limit, under or over: slowed by the margin only
    for worst in (1.0 - 0.5 * ROUNDING_SCALE, 1.0, 1.0 + 0.5 * ROUNDING_SCALE):
        scale = fitted_time_scale(np.array([0.2, worst]), rounding)
        assert scale == max(1.0, worst) * (1.0 + ROUNDING_SCALE)
        assert worst / scale < 1.0
    # a real slow-down keeps the margin for the values between the checked instants
    assert fitted_time_scale(np.array([1.01]), rounding) == 1.01 * (1.0 + SCALE_MARGIN)
    # a profile whose own rounding is larger gets a margin of 1e3 times that
    assert fitted_time_scale(np.array([1.0]), 1e-11) == 1.0 + 1e-8


def test_long_arc_keeps_its_lateral_limit_exactly():
    # 9.4 m of arc at the lateral limit, 123 s: the former smoothing's rounding (growing
    # with L T) put it over the limit by ~1e-8 and so slowed it by SCALE_MARGIN, 1e-3
    radius, a_lat = 3.0, 0.002
    th = np.linspace(0.0, math.pi, 401)
    path = ArcLengthPath(radius * th, np.stack([radius * np.sin(th),
                                                radius - radius * np.cos(th)], axis=1))
    limits = TimingLimits(max_lateral_accel_mps2=a_lat, max_jerk_mps3=0.0)
    traj, report = optimal_trajectory(path, limits, NOMINAL, 300)
    assert report.binding["lateral_accel"]
    prof = traj.profile.evaluate(np.linspace(0.0, traj.duration_s, 20001))
    geom = path_geometry(traj.path, prof[0])
    speed, accel = path_speed_accel(geom, prof[2], prof[1] ** 2)
    assert np.max(np.abs(geom.curvature_per_m) * speed**2) <= a_lat
    assert np.max(speed) <= limits.max_speed_mps
    assert np.max(np.abs(accel)) <= limits.max_accel_mps2
    tau = wheel_torques(geom, prof[2], prof[1] ** 2, NOMINAL)
    assert np.abs(tau).max() <= limits.usable_torque_Nm
    # the planner's own check agrees, at its instants: no slow-down is left to do
    assert np.max(limit_ratios(traj.profile, traj.path, NOMINAL, limits)[1]) < 1.0
    # the fits cost next to nothing: within 1e-6 of the grid optimum and the smoothing
    smoothed = report.grid_duration_s + 2 * 0.01
    assert traj.duration_s <= smoothed * (1 + 1e-6)
