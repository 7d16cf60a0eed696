"""The planner's edge cases: start = goal, a query along an obstacle edge, narrow gaps."""

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from wmr_opt.cli import cli
from wmr_opt.planning.geometry import build_free_space, map_from_dict
from wmr_opt.planning.pipeline import plan_path
from wmr_opt.planning.smoothing import smooth

#: A triangle with an edge on the line y = x + 4, from (2, 6) to (5, 9).
EDGE_MAP = {"bounds": [0, 0, 10, 10], "obstacles": [[[2, 6], [5, 9], [1, 9]]]}

#: Pre-grown walls (a point robot) leaving a 0.05 m slot between them: the path turns
#: round each wall's end in a gap far narrower than the turn radius of 0.1 m.
SLIT = """
bounds = [0, 0, 1.2, 1]
obstacles = [[[0.5, 0.0], [0.52, 0.0], [0.52, 0.9], [0.5, 0.9]],
             [[0.57, 0.1], [0.59, 0.1], [0.59, 1.0], [0.57, 1.0]]]
start = [0.3, 0.5]
goal = [0.8, 0.5]
robot_radius_m = 0.0
"""


def _plan_json(tmp_path, text, *extra):
    path = tmp_path / "map.toml"
    path.write_text(text)
    res = CliRunner().invoke(cli, ["plan", str(path), "--json", *extra])
    assert res.exit_code == 0, res.output
    return json.loads(res.output)


@pytest.mark.parametrize("timing", ["cruise", "optimal"])
def test_start_equal_to_goal_holds_the_pose(tmp_path, timing):
    doc = _plan_json(tmp_path, "bounds = [0, 0, 3, 2]\nobstacles = []\nstart = [0.3, 0.4]\n"
                     "goal = [0.3, 0.4]\nstart_heading_deg = 30\n", "--timing", timing)
    assert doc["smoothing"] == "hold" and doc["duration_s"] == 0.0
    assert doc["smoothed_length_m"] == 0.0 and doc["bounds_exceeded"] == []
    assert doc["min_clearance_m"] == pytest.approx(0.3)
    s = doc["samples"]
    assert (s["x_m"], s["y_m"], s["speed_mps"]) == ([0.3], [0.4], [0.0])
    assert s["heading_rad"] == pytest.approx([np.radians(30.0)], abs=1e-12)


def test_hold_trajectory_is_at_rest_at_all_times():
    result = plan_path(map_from_dict({**EDGE_MAP, "start": [3, 3], "goal": [3, 3]}))
    ref = result.trajectory.evaluate(np.array([-1.0, 0.0, 5.0]))
    assert np.array_equal(ref.x[0], [3.0] * 3) and np.array_equal(ref.y[0], [3.0] * 3)
    assert not np.any(ref.x[1:]) and not np.any(ref.y[1:]) and not np.any(ref.phi[1:])


@pytest.mark.parametrize("start, goal", [((4.1, 8.1), (4.0, 8.0)), ((4.0, 8.0), (4.1, 8.1))])
def test_query_along_an_obstacle_edge_is_the_straight_edge(start, goal):
    result = plan_path(map_from_dict({**EDGE_MAP, "start": list(start), "goal": list(goal)}))
    assert len(result.shortest.points) == 2
    smoothed = result.smoothed
    assert smoothed.method in ("cubic", "polyline")
    assert smoothed.check.collision_free and smoothed.check.min_clearance_m == 0.0
    assert smoothed.check.max_curvature_per_m < 1e-6
    assert smoothed.check.length_m == pytest.approx(np.sqrt(0.02), rel=1e-12)
    end = result.trajectory.evaluate(np.array([result.trajectory.duration_s]))
    assert (end.x[0, 0], end.y[0, 0]) == goal


def test_smoothing_falls_back_to_the_polyline_when_nothing_smooth_is_free():
    # a straight polyline along a wall of the free space, and a start heading across it
    # that no smooth path can honour without leaving the free space: not an error
    free = build_free_space((0.0, 0.0, 1.0, 1.0), [], 0.0)
    out = smooth(np.array([[0.0, 0.5], [0.0, 0.9], [0.4, 0.9]]), free,
                 start_heading_rad=np.pi)
    assert out.method == "polyline" and out.check.collision_free
    assert np.array_equal(out.polyline, [[0.0, 0.5], [0.0, 0.9], [0.4, 0.9]])


def test_narrow_pre_grown_gap_is_reported_never_silent(tmp_path):
    # no turn of radius 0.1 m fits the 0.05 m slot: the robot stops and turns on the
    # spot at the wall ends, and the path keeps the map's bounds (it used to be a fillet
    # bending at ~100 1/m, driven at a tenth of the cruise speed all the way)
    doc = _plan_json(tmp_path, SLIT)
    check = doc["smoothing_check"]
    assert set(check) == {"collision_free", "min_clearance_m", "max_curvature_per_m",
                          "max_curvature_rate_per_m2", "max_curvature_jump_per_m",
                          "length_m"}
    assert doc["smoothing"] == "stops" and check["collision_free"]
    assert check["max_curvature_per_m"] <= 10.0
    assert check["max_curvature_rate_per_m2"] <= 100.0
    assert doc["bounds_exceeded"] == []
    assert doc["max_curvature_per_m"] == check["max_curvature_per_m"]
    assert doc["max_curvature_rate_per_m2"] == check["max_curvature_rate_per_m2"]
    # the stops are listed: at the polyline's corners round the wall ends, in order
    stops = doc["stops"]
    corners = [tuple(p) for p in doc["path"][1:-1]]
    assert stops and all(tuple(s["position_m"]) in corners for s in stops)
    assert set(stops[0]) == {"arc_length_m", "position_m", "turn_rad"}
    arcs = [s["arc_length_m"] for s in stops]
    assert arcs == sorted(arcs) and 0.0 < arcs[0] and arcs[-1] < check["length_m"]
    assert all(0.0 < abs(s["turn_rad"]) <= math.pi for s in stops)
    # at the map's cruise speed between the stops, not slowed all the way
    v = np.array(doc["samples"]["speed_mps"])
    assert doc["cruise_speed_mps"] == 0.1 and np.max(v) == pytest.approx(0.1, rel=1e-9)
    yaw_rate = np.abs(np.diff(np.unwrap(doc["samples"]["heading_rad"]))) / 0.05
    assert np.max(yaw_rate) <= 0.1 * 10.0 * 1.001  # the turns: at most v kappa_max
    path = tmp_path / "map.toml"
    res = CliRunner().invoke(cli, ["plan", str(path)])
    assert res.exit_code == 0 and "smoothed (stops)" in res.output
    assert "warning: the smoothed path exceeds" not in res.output


def test_polyline_fallback_is_driven_with_stops_and_turns_on_the_spot():
    from wmr_opt.planning.pipeline import reference_of

    free = build_free_space((0.0, 0.0, 1.0, 1.0), [], 0.0)
    out = smooth(np.array([[0.0, 0.5], [0.0, 0.9], [0.4, 0.9]]), free,
                 start_heading_rad=np.pi)
    plan_map = map_from_dict({"bounds": [0, 0, 1, 1], "obstacles": [], "start": [0, 0.5],
                              "goal": [0.4, 0.9], "start_heading_deg": 180.0})
    traj = reference_of(out, plan_map, 0.1, 0.05)
    t = np.linspace(-1.0, traj.duration_s + 1.0, 40001)
    ref = traj.evaluate(t)
    assert (ref.x[0, 0], ref.y[0, 0], ref.phi[0, 0]) == (0.0, 0.5, pytest.approx(np.pi))
    assert (ref.x[0, -1], ref.y[0, -1]) == pytest.approx((0.4, 0.9), abs=1e-12)
    assert ref.phi[0, -1] == pytest.approx(0.0, abs=1e-12)
    # the robot is on the polyline throughout: x = 0 on the first leg, y = 0.9 after
    assert np.all((np.abs(ref.x[0]) < 1e-12) | (np.abs(ref.y[0] - 0.9) < 1e-12))
    turning = np.abs(ref.phi[1]) > 0
    assert np.all(ref.speed_mps[turning] == 0.0)  # turns on the spot only
    assert np.max(np.abs(ref.phi[1])) == pytest.approx(0.1 * 10.0, rel=1e-6)
    dt = t[1] - t[0]
    # heading and position continuous: their rates are the derivatives reported
    assert np.max(np.abs(np.gradient(ref.phi[0], dt) - ref.phi[1])[2:-2]) < 1e-5
    assert np.max(np.abs(np.gradient(ref.y[0], dt) - ref.y[1])[2:-2]) < 1e-5
