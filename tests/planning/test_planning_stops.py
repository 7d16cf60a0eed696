"""Tight maps: stops and turns on the spot only where no smooth turn fits (issue 22).

The issue's grid: a wall A and a wall B leave a channel ``bx - 1`` wide (5 to 20 cm)
and ``1 - by`` tall that the shortest path runs through. Where no curvature-continuous
turn within the bounds fits, the robot stops at that corner and turns on the spot;
everywhere else the path is smooth and within the bounds, timed at the cruise speed.
"""

import itertools
import math

import numpy as np
import pytest

from wmr_opt.model.params import RobotParams
from wmr_opt.planning.geometry import PlanningMap
from wmr_opt.planning.pipeline import plan_path, plan_stops, turn_limits
from wmr_opt.planning.smoothing import check_path
from wmr_opt.planning.smoothing.smooth import MAX_LENGTH_RATIO
from wmr_opt.trajectory import (
    SMOOTHSTEP_PEAK_RATE,
    ArcLengthPath,
    JoinedPath,
    PathStop,
    StopsTrajectory,
    turn_duration_s,
    wrap_angle,
)

SPEED, ACCEL, KAPPA, RATE = 0.1, 0.05, 10.0, 100.0
#: Each leg's two ramps take ``1.875 v / a`` beyond ``L / v`` (SpeedProfile).
RAMP_S = SMOOTHSTEP_PEAK_RATE * SPEED / ACCEL

GRID = list(itertools.product((0.6, 0.8, 0.9, 0.95), (1.05, 1.1, 1.2), (0.3, 0.6)))
#: Four maps that need a stop (5 and 10 cm channels) and their 20 cm neighbours.
SUBSET = [(0.8, 1.05, 0.3), (0.8, 1.1, 0.6), (0.9, 1.05, 0.6), (0.95, 1.05, 0.3)]


def tight_map(by: float, bx: float, gy: float) -> PlanningMap:
    """The issue's map: walls A and B, start (0.3, 1.6), goal (2.2, gy), a point robot."""
    wall_a = np.array([[0.5, 0.0], [1.0, 0.0], [1.0, 1.0], [0.5, 1.0]])
    wall_b = np.array([[bx, by], [bx + 0.5, by], [bx + 0.5, 3.0], [bx, 3.0]])
    return PlanningMap((0.0, 0.0, 2.5, 3.0), (wall_a, wall_b), (0.3, 1.6), (2.2, gy))


def _check_plan(by: float, bx: float, gy: float):
    result = plan_path(tight_map(by, bx, gy))
    smoothed, traj = result.smoothed, result.trajectory
    # within every bound: collision-free (also on a finer check), curvature, rate, length
    for check in (smoothed.check, check_path(smoothed.path, result.free, 0.001)):
        assert check.collision_free
        assert check.max_curvature_per_m <= KAPPA
        assert check.max_curvature_rate_per_m2 <= RATE
        assert check.length_m <= MAX_LENGTH_RATIO * result.shortest.length_m * (1 + 1e-12)
    stops = plan_stops(result)
    if smoothed.method == "stops":
        assert stops and list(smoothed.stops) == stops
        corners = [tuple(p) for p in result.shortest.points[1:-1]]
        assert all(stop.position_m in corners for stop in stops)
        arcs = [stop.arc_length_m for stop in stops]
        assert arcs == sorted(arcs) and 0.0 < arcs[0] and arcs[-1] < smoothed.check.length_m
    else:
        assert stops == []
    # the duration: the length at cruise speed, each leg's ramps, the turns, no more
    rate, accel = turn_limits(result.map, SPEED)
    turns = sum(turn_duration_s(stop.turn_rad, rate, accel) for stop in stops)
    budget = smoothed.check.length_m / SPEED + (len(stops) + 1) * RAMP_S + turns
    assert traj.duration_s == pytest.approx(budget, rel=1e-9)
    return result


@pytest.mark.parametrize("by, bx, gy", SUBSET)
def test_tight_map_keeps_the_bounds_and_stops_only_where_needed(by, bx, gy):
    result = _check_plan(by, bx, gy)
    assert result.smoothed.method == "stops"
    assert len(result.smoothed.stops) == 1  # one corner of the channel, not both
    # no blown-up duration: within 30 % of the map with a 20 cm channel (no stop there;
    # before, these plans took 95-265 s against the neighbours' 26-33 s)
    wide = _check_plan(by, 1.2, gy)
    assert wide.smoothed.method != "stops" and plan_stops(wide) == []
    assert result.trajectory.duration_s <= 1.3 * wide.trajectory.duration_s


@pytest.mark.slow
@pytest.mark.parametrize("by, bx, gy", GRID)
def test_every_tight_map_of_the_grid_keeps_the_bounds(by, bx, gy):
    result = _check_plan(by, bx, gy)
    assert len(plan_stops(result)) <= 1
    assert result.trajectory.duration_s <= 1.3 * (result.shortest.length_m / SPEED
                                                  + RAMP_S)


def test_cruise_timing_slows_only_near_the_stops():
    result = plan_path(tight_map(0.8, 1.05, 0.3))
    traj = result.trajectory
    stops = result.smoothed.stops
    t = np.linspace(0.0, traj.duration_s, 200001)
    s = traj.profile.evaluate(t)
    ref = traj.evaluate(t)
    # a ramp covers v T / 2 of the leg: beyond that from a stop or an end, cruise exactly
    ramp_m = SPEED * RAMP_S / 2
    ends = np.array([0.0, traj.path.length_m] + [stop.arc_length_m for stop in stops])
    far = np.min(np.abs(s[0][:, None] - ends[None, :]), axis=1) > ramp_m + 1e-9
    assert np.mean(far) > 0.4  # most of the time (measured: 48 %)
    np.testing.assert_allclose(s[1][far], SPEED, rtol=1e-12)  # ds/dt: the cruise speed
    # the robot's speed |dP/ds| ds/dt (|dP/ds| = 1 to the quintic fit's 2e-6)
    np.testing.assert_allclose(ref.speed_mps[far], SPEED, rtol=1e-5)
    assert np.max(s[1]) <= SPEED * (1 + 1e-12)
    assert np.max(np.abs(s[2])) <= ACCEL * (1 + 1e-9)  # the map's acceleration limit
    # at each stop the robot rests while it turns on the spot
    for stop in stops:
        j = int(np.argmin(np.abs(traj.profile.leg_offsets_m - stop.arc_length_m)))
        start = traj.profile.leg_starts_s[j]
        at = (t >= start - traj.turns_s[j]) & (t <= start)
        assert traj.turns_s[j] > 0 and np.count_nonzero(at) > 2
        assert np.max(ref.speed_mps[at]) < 1e-12
        assert np.allclose(s[0][at], stop.arc_length_m, rtol=0.0, atol=1e-12)
        turned = wrap_angle(ref.phi[0][at][-1] - ref.phi[0][at][0])
        assert turned == pytest.approx(stop.turn_rad, abs=1e-9)


def _two_legs(turn_deg: float) -> tuple[JoinedPath, PathStop]:
    """Two straight legs of 0.5 m meeting at (0.5, 0) with a turn of ``turn_deg``."""
    turn = math.radians(turn_deg)
    s = np.linspace(0.0, 0.5, 11)
    first = ArcLengthPath(s, np.stack([s, 0 * s], axis=1))
    second = ArcLengthPath(s, np.stack([0.5 + s * math.cos(turn), s * math.sin(turn)], axis=1))
    return JoinedPath([first, second]), PathStop(0.5, (0.5, 0.0), 0.0, turn)


@pytest.mark.parametrize("turn_deg", [90.0, -150.0, 2.0])
def test_a_stop_is_rest_then_a_turn_within_the_limits_then_rest(turn_deg):
    path, stop = _two_legs(turn_deg)
    traj = StopsTrajectory(path, [stop], SPEED, ACCEL, SPEED * KAPPA, SPEED**2 * RATE)
    dt = 1e-4
    t = np.arange(0.0, traj.duration_s + dt / 2, dt)
    ref = traj.evaluate(t)
    # the heading turns from the first leg's to the second's, at rest, within the limits
    assert ref.phi[0][0] == 0.0
    assert ref.phi[0][-1] == pytest.approx(math.radians(turn_deg), abs=1e-12)
    assert np.max(np.abs(ref.phi[1])) <= SPEED * KAPPA * (1 + 1e-9)
    assert np.max(np.abs(ref.phi[2])) <= SPEED**2 * RATE * (1 + 1e-9)
    start = traj.profile.leg_starts_s[1]
    turning = (t > start - traj.turns_s[1]) & (t < start)
    assert np.max(ref.speed_mps[turning]) < 1e-12  # on the spot
    assert np.max(np.abs(ref.phi[1][~turning])) < 1e-9  # straight legs: no turn there
    assert np.allclose(ref.x[0][turning], 0.5, atol=1e-12)
    # position to its third derivative and heading to its second are continuous: each
    # step between samples is the next derivative's size times dt, at most
    for k, bound in ((0, SPEED), (1, ACCEL), (2, 0.2)):
        assert np.max(np.abs(np.diff(ref.x[k]))) <= 1.01 * bound * dt
        assert np.max(np.abs(np.diff(ref.y[k]))) <= 1.01 * bound * dt
    dphi = wrap_angle(np.diff(ref.phi[0]))
    assert np.max(np.abs(dphi)) <= 1.01 * SPEED * KAPPA * dt
    assert np.max(np.abs(np.diff(ref.phi[1]))) <= 1.01 * SPEED**2 * RATE * dt
    # the rest before and after the turn, and the second leg's start from rest
    turn_s = traj.turns_s[1]
    assert turn_s == turn_duration_s(math.radians(turn_deg), SPEED * KAPPA, SPEED**2 * RATE)
    assert traj.duration_s == pytest.approx(1.0 / SPEED + 2 * RAMP_S + turn_s, rel=1e-12)


def test_the_law_tracks_a_plan_with_a_stop_from_rest_to_rest_within_the_wheel_limits(
        tmp_path):
    from wmr_opt.sim.scenario import scenario_from_dict

    (tmp_path / "map.toml").write_text(
        "bounds = [0, 0, 2.5, 3.0]\n"
        "obstacles = [[[0.5, 0], [1, 0], [1, 1], [0.5, 1]],\n"
        "             [[1.05, 0.8], [1.55, 0.8], [1.55, 3], [1.05, 3]]]\n"
        "start = [0.3, 1.6]\ngoal = [2.2, 0.3]\nrobot_radius_m = 0.0\n")
    data = {"reference": {"kind": "plan", "map": "map.toml"},
            "initial": {"position_m": [0.3, 1.6], "heading_deg": -40.0},
            "controller": {"boundary_layer": [0.005, 0.01], "wheel_torque_limit_Nm": 20.0},
            "simulation": {"duration_s": 42.0, "rms_after_s": 1.0}}
    scenario = scenario_from_dict(data, tmp_path)
    traj = scenario.reference
    assert isinstance(traj, StopsTrajectory) and len(traj.stops) == 1
    run = scenario.run(record=True)
    m = {k: float(v[0]) for k, v in run.metrics.items()}
    assert not m["diverged"] and m["saturation_fraction"] == 0.0
    assert m["peak_wheel_torque_Nm"] <= 20.0
    assert m["max_error_m"] <= 0.01  # within 1 cm of the reference throughout
    assert m["arrived_at_s"] <= traj.duration_s + 1.0 and m["final_error_m"] <= 1e-3
    # rest, the turn on the spot at the stop, rest: the robot's heading follows the
    # reference's there, and its wheels stay within what the smooth path asks
    trace = run.trace
    t = trace.t_s
    ref = traj.evaluate(t)
    v, w = trace.channels["v_mps"][:, 0], trace.channels["w_radps"][:, 0]
    turning = np.abs(ref.phi[1]) > 1e-6
    turning &= ref.speed_mps < 1e-12
    assert np.any(turning)
    assert np.max(np.abs(v[turning])) < 0.01
    heading_error = wrap_angle(trace.channels["phi_rad"][:, 0] - ref.phi[0])
    assert np.max(np.abs(heading_error[turning])) < 0.05
    robot = scenario.nominal if hasattr(scenario, "nominal") else RobotParams()
    wheel = (np.abs(v) + robot.half_track_m * np.abs(w)) / robot.wheel_radius_m
    smooth_peak = SPEED * (1 + robot.half_track_m * KAPPA) / robot.wheel_radius_m
    assert np.max(wheel) <= 1.05 * smooth_peak
    assert np.abs(v[-1]) < 1e-3 and np.abs(w[-1]) < 1e-2  # at rest at the goal


def test_optimal_timing_keeps_the_stops_in_the_cli_and_the_pipeline(tmp_path):
    """`plan --timing optimal` and the pipeline's plan stage share one rule: a plan with
    stops keeps its rest-to-rest timing (one arc-length profile cannot stop and turn)."""
    import json

    from click.testing import CliRunner

    from wmr_opt.cli import cli
    from wmr_opt.planning.pipeline import optimal_timing_applies

    by, bx, gy = SUBSET[0]
    result = plan_path(tight_map(by, bx, gy))
    assert result.smoothed.method == "stops" and not optimal_timing_applies(result.smoothed)
    wide = plan_path(tight_map(by, 1.2, gy))
    assert optimal_timing_applies(wide.smoothed)
    map_file = tmp_path / "tight.toml"
    map_file.write_text(
        "bounds = [0.0, 0.0, 2.5, 3.0]\nstart = [0.3, 1.6]\n"
        f"goal = [2.2, {gy}]\nrobot_radius_m = 0.0\nclearance_m = 0.0\n"
        "obstacles = [[[0.5, 0.0], [1.0, 0.0], [1.0, 1.0], [0.5, 1.0]],\n"
        f"  [[{bx}, {by}], [{bx + 0.5}, {by}], [{bx + 0.5}, 3.0], [{bx}, 3.0]]]\n")
    out = {}
    for timing in ("cruise", "optimal"):
        run = CliRunner().invoke(cli, ["plan", str(map_file), "--json", "--timing", timing])
        assert run.exit_code == 0, run.output
        out[timing] = json.loads(run.output)
    assert out["optimal"]["stops"] == out["cruise"]["stops"] and out["cruise"]["stops"]
    assert out["optimal"]["duration_s"] == out["cruise"]["duration_s"]
    assert out["cruise"]["duration_s"] == pytest.approx(result.trajectory.duration_s)
