"""The cruise timing slows down only where the path is sharper than the bounds (issue 22).

The paper's cubic spline through a kinked polyline bends at up to 10.1 1/m with
``|dkappa/ds|`` up to 595 1/m^2 on one short piece (bounds: 10 1/m, 100 1/m^2). Before,
the whole path was driven at ``v sqrt(100 / 595)`` = 0.041 m/s (67.1 s); now only the
piece and the ramps into and out of it are slow.
"""

import logging
import math

import numpy as np
import pytest

from wmr_opt.planning.geometry import build_free_space, map_from_dict
from wmr_opt.planning.pipeline import exceeds_bounds, reference_of
from wmr_opt.planning.smoothing import check_path
from wmr_opt.planning.smoothing.smooth import SmoothedPath
from wmr_opt.planning.smoothing.verify import curvature_profile
from wmr_opt.planning.timing import bounded_cruise_trajectory, timed_trajectory
from wmr_opt.planning.topp_profile import SmoothProfile
from wmr_opt.trajectory import ArcLengthPath, SpeedProfile

SPEED, ACCEL, KAPPA, RATE = 0.1, 0.05, 10.0, 100.0
KINKED = np.array([[0.0, 0.0], [1.0, 0.0], [1.005, 0.02], [1.5, 0.03], [2.5, 0.03]])


def _plan(points: np.ndarray) -> tuple[SmoothedPath, object]:
    path = ArcLengthPath.through_waypoints(points)
    free = build_free_space((-0.5, -0.5, 3.0, 0.5), [], 0.0)
    smoothed = SmoothedPath(path, "cubic", check_path(path, free), 0.0, points)
    plan_map = map_from_dict({"bounds": [-0.5, -0.5, 3.0, 0.5], "obstacles": [],
                              "start": points[0].tolist(), "goal": points[-1].tolist(),
                              "speed_mps": SPEED, "max_accel_mps2": ACCEL,
                              "max_curvature_per_m": KAPPA,
                              "max_curvature_rate_per_m2": RATE})
    return smoothed, plan_map


def _caps(path: ArcLengthPath, s: np.ndarray) -> np.ndarray:
    """``min(v, v kappa_max / |kappa|, v sqrt(rate_max / |dkappa/ds|))`` [m/s]."""
    kappa, rate = (np.abs(x) for x in curvature_profile(path, s))
    with np.errstate(divide="ignore"):
        return np.minimum.reduce([np.full(s.shape, SPEED), SPEED * KAPPA / kappa,
                                  SPEED * np.sqrt(RATE / rate)])


def test_the_cruise_timing_slows_down_only_on_the_sharp_piece(caplog):
    smoothed, plan_map = _plan(KINKED)
    check = smoothed.check
    assert exceeds_bounds(smoothed, plan_map)
    assert check.max_curvature_rate_per_m2 > 5 * RATE and check.max_curvature_per_m > KAPPA
    with caplog.at_level(logging.WARNING):
        traj = reference_of(smoothed, plan_map, SPEED, ACCEL)
    path = smoothed.path
    # the warning says where and how much
    warning = " ".join(r.getMessage() for r in caplog.records)
    assert "1 piece(s)" in warning and "lowered there only, to 0.041" in warning
    _, pieces = bounded_cruise_trajectory(path, SPEED, ACCEL, KAPPA, RATE)
    assert len(pieces) == 1
    piece = pieces[0]
    assert 1.0 < piece.start_m < piece.end_m < 1.25  # at the kink, a few cm long
    t = np.linspace(0.0, traj.duration_s, 100001)
    s = traj.profile.evaluate(t)
    ref = traj.evaluate(t)
    # speed within the cruise speed and the caps of the bounds, everywhere
    # (the robot's speed |dP/ds| ds/dt: the fit's |dP/ds| is 1 % off 1 at the kink)
    assert np.max(s[1]) <= SPEED * (1 + 1e-12)
    caps = _caps(path, s[0])
    slow = caps < SPEED
    assert np.all(ref.speed_mps[slow] <= caps[slow] * (1 + 1e-9))
    assert np.min(ref.speed_mps[(s[0] > piece.start_m) & (s[0] < piece.end_m)]) < 0.5 * SPEED
    # the yaw rate kappa v: within what the bounds allow at the cruise speed
    assert np.max(np.abs(ref.phi[1])) <= SPEED * KAPPA * (1 + 1e-6)
    # the map's acceleration limit on the ramps, the start and the stop
    assert np.max(np.abs(s[2])) <= ACCEL * (1 + 1e-9)
    # the cruise speed exactly beyond the ramps: a ramp to or from rest covers
    # v^2 / (2 a) = 0.1 m and the smoothing (two boxes of w = 0.875 s) v w = 0.0875 m
    # more, plus a node interval of the speed grid (11 mm); around the piece, the caps
    # are spread by 2 v w = 0.175 m (the positions the smoothing averages)
    width = 0.4375 * SPEED / ACCEL
    ramp_m = SPEED**2 / (2 * ACCEL) + SPEED * width + 0.012
    spread_m = ramp_m + 2 * SPEED * width
    far = ((s[0] > ramp_m) & (s[0] < path.length_m - ramp_m)
           & ((s[0] < piece.start_m - spread_m) | (s[0] > piece.end_m + spread_m)))
    assert np.mean(far) > 0.3  # of the time (measured: 33 %)
    np.testing.assert_allclose(s[1][far], SPEED, rtol=1e-12)
    # (the robot's speed: the paper's spline is timed by its sampled arc length, so its
    # |dP/ds| is 1 to within 1 %, as before)
    np.testing.assert_allclose(ref.speed_mps[far], SPEED, rtol=1e-2)
    # position continuous to its third derivative: each step between samples is at most
    # the next derivative's largest size times dt (a jump would be far more), and the
    # third derivative's largest step halves with dt (a jump's would not)
    dt = t[1] - t[0]
    fine = traj.evaluate(np.linspace(0.0, traj.duration_s, 2 * t.size - 1))
    for r, r_fine in ((ref.x, fine.x), (ref.y, fine.y)):
        for k in range(3):
            assert np.max(np.abs(np.diff(r[k]))) <= 1.01 * np.max(np.abs(r[k + 1])) * dt, k
        step, step_fine = (np.max(np.abs(np.diff(x[3]))) for x in (r, r_fine))
        assert step_fine < 0.6 * step
    assert (ref.x[0][-1], ref.y[0][-1]) == pytest.approx(tuple(KINKED[-1]), abs=1e-9)
    assert s[1][0] == s[1][-1] == 0.0
    # far below the whole-path slow-down's duration (before: the whole path at 0.041 m/s)
    factor = min(KAPPA / check.max_curvature_per_m,
                 math.sqrt(RATE / check.max_curvature_rate_per_m2))
    whole = timed_trajectory(path, SPEED * factor, ACCEL).duration_s
    plain = timed_trajectory(path, SPEED, ACCEL).duration_s
    assert whole > 65.0  # measured 67.1 s
    assert traj.duration_s < 0.6 * whole  # measured 36.7 s
    assert traj.duration_s < 1.25 * plain  # the path within the bounds: 30.6 s


def test_a_path_within_the_bounds_keeps_the_cruise_timing_bit_for_bit():
    gentle = np.array([[0.0, 0.0], [1.0, 0.0], [1.5, 0.2], [2.5, 0.3]])
    smoothed, plan_map = _plan(gentle)
    assert not exceeds_bounds(smoothed, plan_map)
    traj = reference_of(smoothed, plan_map, SPEED, ACCEL)
    assert type(traj.profile) is SpeedProfile
    assert traj.profile == timed_trajectory(smoothed.path, SPEED, ACCEL).profile
    again, pieces = bounded_cruise_trajectory(smoothed.path, SPEED, ACCEL, KAPPA, RATE)
    assert pieces == [] and again.profile == traj.profile
    sharp, _ = bounded_cruise_trajectory(_plan(KINKED)[0].path, SPEED, ACCEL, KAPPA, RATE)
    assert isinstance(sharp.profile, SmoothProfile)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, None])
def test_the_local_slow_down_needs_an_acceleration_limit(bad):
    from wmr_opt.errors import ConfigError

    path = _plan(KINKED)[0].path
    with pytest.raises(ConfigError, match="max_accel_mps2"):
        bounded_cruise_trajectory(path, SPEED, bad, KAPPA, RATE)


def test_the_law_tracks_the_locally_slowed_plan_from_rest_to_rest(tmp_path):
    import dataclasses

    from wmr_opt.sim.scenario import scenario_from_dict

    smoothed, plan_map = _plan(KINKED)
    traj = reference_of(smoothed, plan_map, SPEED, ACCEL)
    start = traj.evaluate(np.array([0.0]))  # the spline leaves at -19.4 degrees
    data = {"initial": {"position_m": [0.0, 0.0],
                        "heading_deg": math.degrees(float(start.phi[0][0]))},
            "controller": {"boundary_layer": [0.005, 0.01], "wheel_torque_limit_Nm": 20.0},
            "disturbance": {"constant_Nm": [0.3, 0.3]},
            "simulation": {"duration_s": traj.duration_s + 1.5, "rms_after_s": 1.0}}
    scenario = dataclasses.replace(scenario_from_dict(data, tmp_path), reference=traj)
    m = {k: float(v[0]) for k, v in scenario.run(backend="c").metrics.items()}
    assert not m["diverged"] and m["saturation_fraction"] == 0.0
    assert m["peak_wheel_torque_Nm"] <= 0.1 * 20.0  # measured 1.04 N m (whole-path: 0.85)
    assert m["max_error_m"] <= 1e-3  # measured 0.50 mm
    assert traj.duration_s <= m["arrived_at_s"] <= traj.duration_s + 1.0


def test_plan_slow_pieces_lists_where_the_cruise_timing_slows_down():
    """What `plan --json` lists as `slow_pieces`: the pieces the timing slows, no others."""
    from wmr_opt.planning.pipeline import PlanResult, plan_slow_pieces

    smoothed, plan_map = _plan(KINKED)
    traj = reference_of(smoothed, plan_map, SPEED, ACCEL)
    result = PlanResult(plan_map, None, None, None, smoothed, traj)
    _, pieces = bounded_cruise_trajectory(smoothed.path, SPEED, ACCEL, KAPPA, RATE)
    assert plan_slow_pieces(result) == pieces and len(pieces) == 1
    piece = pieces[0]
    assert 0.9 < piece.start_m <= piece.end_m < 1.3 and piece.speed_mps < SPEED
    smooth, smooth_map = _plan(np.array([[0.0, 0.0], [1.0, 0.0], [2.5, 0.3]]))
    assert not exceeds_bounds(smooth, smooth_map)
    calm = PlanResult(smooth_map, None, None, None, smooth,
                      reference_of(smooth, smooth_map, SPEED, ACCEL))
    assert plan_slow_pieces(calm) == []
