import math

import numpy as np
import pytest

from wmr_opt.planning.geometry import build_free_space, map_from_dict
from wmr_opt.planning.maps import random_free_points, random_obstacles
from wmr_opt.planning.pipeline import margin_replanner, plan_path, trajectory_from_map
from wmr_opt.planning.search import Planner
from wmr_opt.planning.smoothing import check_path, clean_polyline, cubic_spline, smooth
from wmr_opt.planning.timing import timed_trajectory

TWO_WALLS = {"bounds": [0, 0, 3, 2],
             "obstacles": [[[0.8, 0.3], [1.2, 0.3], [1.2, 1.3], [0.8, 1.3]],
                           [[1.8, 0.7], [2.2, 0.7], [2.2, 1.9], [1.8, 1.9]]],
             "start": [0.3, 0.3], "goal": [2.7, 1.7], "robot_radius_m": 0.12}


def test_plain_cubic_spline_leaves_free_space_here():
    # The paper's smoother on a shortest path: it cuts the obstacle corners.
    result = plan_path(map_from_dict(TWO_WALLS))
    cubic = cubic_spline(result.shortest.points)
    assert not check_path(cubic, result.free).collision_free


@pytest.mark.parametrize("heading_deg", [None, 90.0, 180.0])
def test_repaired_path_is_free_bounded_short_and_honours_heading(heading_deg):
    data = dict(TWO_WALLS)
    if heading_deg is not None:
        data["start_heading_deg"] = heading_deg
    result = plan_path(map_from_dict(data))
    check = check_path(result.smoothed.path, result.free, check_spacing_m=0.001)
    assert check.collision_free
    assert check.max_curvature_per_m <= 10.0
    ratio = check.length_m / result.shortest.length_m
    assert ratio >= 1.0 - 1e-9  # never shorter than the shortest path
    if heading_deg is None:
        assert ratio <= 1.01
    ref = result.trajectory.evaluate(np.array([0.0, result.trajectory.duration_s]))
    assert (ref.x[0, -1], ref.y[0, -1]) == (2.7, 1.7)  # exactly at the goal
    assert (ref.x[0, 0], ref.y[0, 0]) == pytest.approx((0.3, 0.3), abs=1e-12)
    if heading_deg is not None:
        err = (ref.phi[0, 0] - math.radians(heading_deg) + math.pi) % (2 * math.pi) - math.pi
        assert abs(err) < 1e-6


def test_start_heading_facing_a_wall_corner_turns_the_long_way_round():
    # Facing the wall corner 0.18 m away: no fillet lead-in of radius 0.1 m fits; the
    # tangent-circle repair's turn the long way round is more than 1 % longer than the
    # shortest path (the length bound the chooser enforces, issue 22), so the robot
    # turns on the spot at the start instead and follows the smooth path from there,
    # within the curvature and rate bounds, curvature-continuous.
    result = plan_path(map_from_dict({**TWO_WALLS, "start_heading_deg": -135.0}))
    check = check_path(result.smoothed.path, result.free, check_spacing_m=0.001)
    assert check.collision_free
    assert result.smoothed.method == "stops"
    (stop,) = result.smoothed.stops
    assert stop.arc_length_m == 0.0 and stop.heading_rad == math.radians(-135.0)
    assert check.length_m <= 1.01 * result.shortest.length_m
    assert check.max_curvature_per_m <= 10.0
    assert check.max_curvature_rate_per_m2 <= 100.0
    ref = result.trajectory.evaluate(np.array([0.0]))
    assert ref.phi[0, 0] == pytest.approx(math.radians(-135.0), abs=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_queries_smoothed_paths_stay_free(seed):
    bounds, obstacles = random_obstacles(12, seed)
    free = build_free_space(bounds, obstacles, 0.12)
    planner = Planner(free)
    pts = random_free_points(free.region, bounds, 6, np.random.default_rng(seed))
    for k in range(3):
        s, g = tuple(pts[2 * k]), tuple(pts[2 * k + 1])
        shortest = planner.query(s, g)
        out = smooth(shortest.points, free, margin_replanner(free, g))
        assert out.check.collision_free
        fine = check_path(out.path, free, check_spacing_m=0.0005)
        assert fine.collision_free
        assert out.check.length_m <= 1.05 * shortest.length_m


def test_trajectory_is_smooth_to_third_derivative_and_has_no_nan():
    result = plan_path(map_from_dict({**TWO_WALLS, "start_heading_deg": 45}))
    traj = result.trajectory
    t = np.linspace(0.0, traj.duration_s, 40001)
    ref = traj.evaluate(t)
    for arr in (ref.x, ref.y, ref.phi):
        assert np.all(np.isfinite(arr))
    dt = t[1] - t[0]
    # each derivative is the time derivative of the previous one (central differences)
    for k in range(3):
        for comp in (ref.x, ref.y):
            fd = (comp[k][2:] - comp[k][:-2]) / (2 * dt)
            scale = np.max(np.abs(comp[k + 1])) + 1e-12
            assert np.max(np.abs(fd - comp[k + 1][1:-1])) < 2e-3 * scale
    # third derivative continuous: no jumps larger than what its own slope explains
    jerk = ref.x[3]
    assert np.max(np.abs(np.diff(jerk))) < 0.05 * np.max(np.abs(jerk))
    assert np.max(ref.speed_mps) == pytest.approx(0.1, rel=1e-2)


def test_duplicate_waypoints_produce_no_nan():
    pts = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 1.0], [1.0, 1.0]])
    assert len(clean_polyline(pts)) == 3
    free = build_free_space((-1, -1, 2, 2), [], 0.0)
    out = smooth(pts, free)
    traj = timed_trajectory(out.path, 0.1, 0.05)
    ref = traj.evaluate(np.linspace(0, traj.duration_s, 500))
    assert np.all(np.isfinite(ref.x)) and np.all(np.isfinite(ref.phi))


def test_trajectory_from_map_file(tmp_path):
    import json

    path = tmp_path / "two_walls.json"
    path.write_text(json.dumps(TWO_WALLS))
    traj = trajectory_from_map(path, speed_mps=0.2)
    ref = traj.evaluate(np.array([traj.duration_s / 2]))
    assert ref.speed_mps[0] == pytest.approx(0.2, rel=1e-6)
    end = traj.evaluate(np.array([traj.duration_s + 1.0]))
    assert (end.x[0, 0], end.y[0, 0]) == (2.7, 1.7)


def test_shipped_paper_map_plans():
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "studies" / "maps" / "paper_map.toml"
    result = plan_path(__import__("wmr_opt.planning", fromlist=["load_map"]).load_map(path))
    assert result.smoothed.check.collision_free
    assert result.smoothed.check.max_curvature_per_m <= 10.0


def _bench_map_queries(n_obstacles, seed, count):
    # the benchmark's map and queries (benchmarks/bench_planner.py): robot radius 0.05 m,
    # 8-sided footprint, walls far away
    bounds, obstacles = random_obstacles(n_obstacles, seed)
    far = (bounds[0] - 50, bounds[1] - 50, bounds[2] + 50, bounds[3] + 50)
    free = build_free_space(far, obstacles, 0.05, 8)
    pts = random_free_points(free.region, bounds, 2 * count, np.random.default_rng(seed))
    return free, pts


def test_small_robot_corners_are_rounded_from_outside_within_one_percent():
    # Queries of the 50-obstacle benchmark map whose repair used to re-plan the whole
    # path with a margin and came out 1.7-3.1 % longer than the shortest polyline.
    from wmr_opt.planning.pipeline import MarginPlanners

    free, pts = _bench_map_queries(50, 2074, 100)
    planner = Planner(free)
    margins = MarginPlanners(free, 8)
    for k in (10, 51, 70):
        s, g = tuple(pts[2 * k]), tuple(pts[2 * k + 1])
        shortest = planner.query(s, g)
        assert not check_path(cubic_spline(shortest.points), free).collision_free
        out = smooth(shortest.points, free, margins.replanner(g))
        fine = check_path(out.path, free, check_spacing_m=0.0005)
        assert fine.collision_free and fine.max_curvature_per_m <= 10.0
        assert 1.0 - 1e-9 <= fine.length_m / shortest.length_m <= 1.01
        assert out.method == "circles" and out.margin_m == 0.0


def test_tangent_circles_put_a_start_close_to_its_corner_on_the_circle():
    # Query 65 of the same map starts 0.10 m before a 113-degree grown corner: inside
    # every circle of radius 0.1 m that contains the corner, so the path starts on it.
    from wmr_opt.planning.smoothing import tangent_circle_path

    free, pts = _bench_map_queries(50, 2074, 100)
    s, g = tuple(pts[130]), tuple(pts[131])
    shortest = Planner(free).query(s, g)
    assert np.hypot(*(shortest.points[1] - shortest.points[0])) < 0.101
    path = tangent_circle_path(shortest.points, 0.125)
    check = check_path(path, free, check_spacing_m=0.0005)
    assert check.collision_free and check.max_curvature_per_m <= 10.0
    assert 1.0 < check.length_m / shortest.length_m <= 1.015
    out = smooth(shortest.points, free, margin_replanner(free, g))
    assert out.check.collision_free and out.check.length_m <= 1.01 * shortest.length_m


def test_tangent_circles_contain_the_corner_and_honour_a_heading():
    from wmr_opt.planning.smoothing import tangent_circle_path

    square = np.array([[1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0]])
    free = build_free_space((-1, -1, 4, 4), [square], 0.05, 8)
    shortest = Planner(free).query((0.2, 0.7), (3.0, 1.6))
    assert len(shortest.points) > 2  # it wraps the grown corner near (2, 1)
    for heading in (None, 1.0, -2.5):
        path = tangent_circle_path(shortest.points, 0.125, start_heading_rad=heading)
        check = check_path(path, free, check_spacing_m=0.0005)
        assert check.collision_free  # round the outside of the corner, not through it
        assert check.max_curvature_per_m <= 10.0
        d = path.evaluate(np.array([0.0, path.length_m]))
        assert np.allclose(d[0, 0], shortest.points[0], atol=1e-12)
        assert np.array_equal(d[0, 1], shortest.points[-1])
        if heading is None:
            assert 1.0 <= check.length_m / shortest.length_m <= 1.002
        else:
            assert np.allclose(d[1, 0], [math.cos(heading), math.sin(heading)], atol=1e-6)
