import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wmr_opt.errors import GeometryError, NoPathError
from wmr_opt.planning.geometry import build_free_space
from wmr_opt.planning.maps import random_free_points, random_obstacles
from wmr_opt.planning.search import Planner, dijkstra, polyline_length

SQUARE = np.array([[1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0]])


def plan(bounds, obstacles, start, goal, growth=0.0):
    free = build_free_space(bounds, obstacles, growth)
    return free, Planner(free).query(start, goal)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), n=st.integers(2, 7),
       growth=st.sampled_from([0.0, 0.04, 0.1]), fill=st.sampled_from([0.6, 1.5]))
def test_random_maps_optimal_and_collision_free(seed, n, growth, fill, brute_force_length,
                                                polyline_in_free):
    # fill 1.5: neighbouring obstacles overlap, so the union and concave merges are used
    bounds, obstacles = random_obstacles(n, seed, fill=fill)
    free = build_free_space(bounds, obstacles, growth, disk_sides=8)
    planner = Planner(free)
    rng = np.random.default_rng(seed)
    pts = random_free_points(free.region, bounds, 4, rng)
    for start, goal in ((pts[0], pts[1]), (pts[2], pts[3])):
        best = brute_force_length(free, start, goal)
        if not math.isfinite(best):  # overlapping obstacles enclosed a pocket
            with pytest.raises(NoPathError):
                planner.query(tuple(start), tuple(goal))
            continue
        res = planner.query(tuple(start), tuple(goal))
        assert polyline_in_free(free, res.points)
        assert res.length_m == pytest.approx(polyline_length(res.points), rel=1e-12)
        assert np.all(res.points[0] == start) and np.all(res.points[-1] == goal)
        assert res.length_m == pytest.approx(best, rel=1e-9, abs=1e-12)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), shift=st.integers(0, 7), flip=st.booleans())
def test_length_invariant_to_orientation_and_vertex_rotation(seed, shift, flip):
    bounds, obstacles = random_obstacles(5, seed)
    changed = []
    for poly in obstacles:
        p = np.roll(poly, shift % len(poly), axis=0)
        changed.append(p[::-1] if flip else p)
    free_a = build_free_space(bounds, obstacles, 0.05, disk_sides=8)
    free_b = build_free_space(bounds, changed, 0.05, disk_sides=8)
    rng = np.random.default_rng(seed)
    s, g = random_free_points(free_a.region, bounds, 2, rng)
    la = Planner(free_a).query(tuple(s), tuple(g)).length_m
    lb = Planner(free_b).query(tuple(s), tuple(g)).length_m
    assert la == pytest.approx(lb, rel=1e-9)


def test_heap_dijkstra_matches_scipy_on_the_graph():
    bounds, obstacles = random_obstacles(8, 3)
    free = build_free_space(bounds, obstacles, 0.05, disk_sides=8)
    planner = Planner(free)
    adj = planner.adjacency()
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra as sp_dijkstra
    g = planner.graph
    n = g.n_nodes
    mat = coo_matrix((np.r_[g.edge_length_m, g.edge_length_m],
                      (np.r_[g.edge_i, g.edge_j], np.r_[g.edge_j, g.edge_i])), shape=(n, n))
    dist = sp_dijkstra(mat.tocsr(), indices=0)
    for target in range(0, n, max(1, n // 10)):
        res = dijkstra(adj, 0, target)
        if math.isfinite(dist[target]):
            assert res.length == pytest.approx(dist[target], rel=1e-12)
            assert res.path[0] == 0 and res.path[-1] == target
            steps = sum(math.dist(g.nodes[a], g.nodes[b]) for a, b in zip(res.path[:-1],
                                                                        res.path[1:], strict=True))
            assert steps == pytest.approx(res.length, rel=1e-12)
            assert 1 <= res.visited <= n
        else:
            assert res.path == [] and res.length == math.inf


# ---------------------------------------------------------------- degenerate cases
def test_collinear_vertex_chain():
    chain = np.array([[1, 1], [1.25, 1], [1.5, 1], [1.75, 1], [2, 1], [2, 2], [1.5, 2],
                      [1, 2], [1, 1.5]], float)
    free, res = plan((0, 0, 3, 3), [chain], (0.5, 0.5), (2.5, 2.5))
    assert res.length_m == pytest.approx(math.hypot(1.5, 0.5) + math.hypot(0.5, 1.5))


@pytest.mark.parametrize("goal, expected", [
    ((2.0, 2.0), math.hypot(1.5, 0.5) + 1.0),  # on a corner (extremitypathfinder: 2x)
    ((2.0, 1.5), math.hypot(1.5, 0.5) + 0.5),  # on an edge
])
def test_goal_on_vertex_and_edge(goal, expected):
    free, res = plan((0, 0, 3, 3), [SQUARE], (0.5, 0.5), goal)
    assert res.length_m == pytest.approx(expected, rel=1e-12)


def test_start_on_vertex_and_edge():
    _, res = plan((0, 0, 3, 3), [SQUARE], (1.0, 1.0), (2.0, 2.0))
    assert res.length_m == pytest.approx(2.0)
    _, res = plan((0, 0, 3, 3), [SQUARE], (1.5, 1.0), (1.5, 2.0))
    assert res.length_m == pytest.approx(2.0)
    _, res = plan((0, 0, 3, 3), [SQUARE], (1.5, 1.0), (2.5, 0.5))
    assert res.length_m == pytest.approx(math.hypot(1.0, 0.5))


def test_goal_inside_obstacle_is_an_error():
    with pytest.raises(GeometryError, match="goal .* inside obstacle 0"):
        plan((0, 0, 3, 3), [SQUARE], (0.5, 0.5), (1.5, 1.5))
    with pytest.raises(GeometryError, match="start .* inside grown obstacle 0"):
        plan((0, 0, 3, 3), [SQUARE], (0.95, 1.5), (0.5, 0.5), growth=0.1)


def test_obstacles_touching_at_a_corner_block_the_gap():
    a, b = SQUARE, SQUARE + 1.0  # touch at (2, 2)
    free, res = plan((0, 0, 4, 4), [a, b], (1.0, 3.0), (3.0, 1.0))
    assert res.length_m == pytest.approx(4.0)  # around a square, not through the corner
    free, res = plan((0, 0, 4, 4), [a, b], (1.5, 2.6), (2.5, 1.4))
    assert res.length_m > math.hypot(1.0, 1.2) + 0.5
    # a path grazing both tips from the same side is fine
    tri_a = np.array([[1, 1], [2, 2], [1, 2]], float)
    tri_b = np.array([[2, 2], [3, 1], [3, 2]], float)
    _, res = plan((0, 0, 4, 4), [tri_a, tri_b], (0.5, 0.5), (3.5, 0.5))
    assert res.length_m == pytest.approx(3.0)


def test_obstacles_sharing_an_edge():
    a, b = SQUARE, SQUARE + [1.0, 0.0]
    _, res = plan((0, 0, 4, 3), [a, b], (1.5, 0.5), (1.5, 2.5))
    assert res.length_m == pytest.approx(2 * math.hypot(0.5, 0.5) + 1.0)


def test_door_narrower_than_robot_is_closed_and_wider_is_open():
    wall_a = np.array([[1.75, 0], [2.25, 0], [2.25, 1.25], [1.75, 1.25]], float)
    wall_b = np.array([[1.75, 1.75], [2.25, 1.75], [2.25, 3], [1.75, 3]], float)  # 0.5 m door
    with pytest.raises(NoPathError):
        plan((0, 0, 4, 3), [wall_a, wall_b], (1.0, 1.5), (3.0, 1.5), growth=0.26)
    _, res = plan((0, 0, 4, 3), [wall_a, wall_b], (1.0, 1.5), (3.0, 1.5), growth=0.24)
    assert res.length_m == pytest.approx(2.0)
    # exactly as wide as the robot: a zero-width gap, closed by default
    with pytest.raises(NoPathError):
        plan((0, 0, 4, 3), [wall_a, wall_b], (1.0, 1.5), (3.0, 1.5), growth=0.25)


def test_u_shaped_obstacle():
    u = np.array([[1, 1], [3, 1], [3, 3], [2.6, 3], [2.6, 1.4], [1.4, 1.4], [1.4, 3], [1, 3]],
                 float)
    _, res = plan((0, 0, 4, 4), [u], (2.0, 2.0), (2.0, 0.5))  # from inside the U
    assert res.length_m == pytest.approx(min(
        math.dist((2, 2), (1.4, 3)) + math.dist((1.4, 3), (1, 3)) + math.dist((1, 3), (1, 1))
        + math.dist((1, 1), (2, 0.5)),
        math.dist((2, 2), (2.6, 3)) + math.dist((2.6, 3), (3, 3)) + math.dist((3, 3), (3, 1))
        + math.dist((3, 1), (2, 0.5))))


def test_pocket_is_no_path():
    bars = [np.array([[1, 1], [4, 1], [4, 1.2], [1, 1.2]], float),
            np.array([[1, 3.8], [4, 3.8], [4, 4], [1, 4]], float),
            np.array([[1, 1], [1.2, 1], [1.2, 4], [1, 4]], float),
            np.array([[3.8, 1], [4, 1], [4, 4], [3.8, 4]], float)]
    with pytest.raises(NoPathError, match="different components"):
        plan((0, 0, 5, 5), bars, (0.5, 0.5), (2.5, 2.5))
    _, res = plan((0, 0, 5, 5), bars, (2.0, 2.0), (3.0, 3.0))
    assert res.length_m == pytest.approx(math.sqrt(2))


def test_graph_is_reused_for_many_queries():
    bounds, obstacles = random_obstacles(10, 5)
    free = build_free_space(bounds, obstacles, 0.05, disk_sides=8)
    planner = Planner(free)
    edges = planner.graph.n_edges
    pts = random_free_points(free.region, bounds, 10, np.random.default_rng(1))
    for k in range(5):
        planner.query(tuple(pts[2 * k]), tuple(pts[2 * k + 1]))
    assert planner.graph.n_edges == edges
