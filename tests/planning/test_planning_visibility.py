"""The compiled visibility build ("grid") gives exactly the edges of today's ("pairs")."""

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wmr_opt.errors import ConfigError
from wmr_opt.planning import visibility
from wmr_opt.planning.geometry import build_free_space
from wmr_opt.planning.maps import random_free_points, random_obstacles
from wmr_opt.planning.predicates import orient_points
from wmr_opt.planning.search import Planner
from wmr_opt.planning.visibility import VisibilityGraph
from wmr_opt.planning.visibility_kernel import (
    GridWalker,
    build_edge_grid,
    load_kernel,
    tangent_pairs,
)

SQUARE = np.array([[1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0]])

needs_kernel = pytest.mark.skipif(load_kernel() is None, reason="no C compiler")


def _edges(graph):
    return set(zip(graph.edge_i.tolist(), graph.edge_j.tolist(), strict=True))


def _assert_same_graph(free):
    grid = VisibilityGraph(free, method="grid")
    pairs = VisibilityGraph(free, method="pairs")
    assert grid.method == "grid" and pairs.method == "pairs"
    assert np.array_equal(grid.nodes, pairs.nodes)
    assert np.array_equal(grid.edge_i, pairs.edge_i)
    assert np.array_equal(grid.edge_j, pairs.edge_j)
    return grid, pairs


def _brute_force_edges(graph):
    """Node pairs tangent at both ends (exact) whose segment GEOS finds in free space."""
    X, A, B = graph.nodes, graph.node_prev, graph.node_next
    i, j = np.triu_indices(len(X), 1)
    keep = (graph.node_component[i] == graph.node_component[j]) & np.any(X[i] != X[j], axis=1)
    i, j = i[keep], j[keep]
    tan = ((orient_points(X[i], B[i], X[j]) * orient_points(X[i], A[i], X[j]) >= 0)
           & (orient_points(X[j], B[j], X[i]) * orient_points(X[j], A[j], X[i]) >= 0))
    i, j = i[tan], j[tan]
    region = graph.free.region
    shapely.prepare(region)
    ok = shapely.covers(region, shapely.linestrings(np.stack([X[i], X[j]], axis=1)))
    return set(zip(i[ok].tolist(), j[ok].tolist(), strict=True))


@needs_kernel
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), n=st.integers(2, 12),
       growth=st.sampled_from([0.0, 0.04, 0.1]), fill=st.sampled_from([0.6, 1.5]))
def test_grid_build_equals_pairs_build_on_random_maps(seed, n, growth, fill):
    # fill 1.5: grown obstacles overlap and merge (concave unions, enclosed pockets)
    bounds, obstacles = random_obstacles(n, seed, fill=fill)
    _assert_same_graph(build_free_space(bounds, obstacles, growth, disk_sides=8))


@needs_kernel
@pytest.mark.parametrize("seed", [3, 11, 29])
def test_grid_build_equals_brute_force_edges(seed):
    bounds, obstacles = random_obstacles(12, seed)
    grid, _ = _assert_same_graph(build_free_space(bounds, obstacles, 0.05, disk_sides=8))
    assert grid.n_edges > 0
    assert _edges(grid) == _brute_force_edges(grid)


def _lattice(k, step=1.0, size=0.5):
    """Axis-aligned squares on a lattice: many exactly collinear vertices."""
    return [SQUARE * size + [step * a, step * b] for a in range(k) for b in range(k)]


DEGENERATE = {
    "collinear lattice": ((0, 0, 4.5, 4.5), _lattice(4), 0.0),
    "collinear chain": ((0, 0, 3, 3), [np.array([[1, 1], [1.25, 1], [1.5, 1], [1.75, 1],
                                                 [2, 1], [2, 2], [1.5, 2], [1, 2], [1, 1.5]],
                                                float)], 0.0),
    "touching corners": ((0, 0, 4, 4), [SQUARE, SQUARE + 1.0, SQUARE + [2.0, 0.0]], 0.0),
    "shared edge": ((0, 0, 4, 3), [SQUARE, SQUARE + [1.0, 0.0]], 0.0),
    "touching after growth": ((0, 0, 5, 3), [SQUARE, SQUARE + [1.2, 0.0],
                                             SQUARE + [2.4, 0.3]], 0.1),
    "pocket (hole)": ((0, 0, 5, 5), [np.array([[1, 1], [4, 1], [4, 1.2], [1, 1.2]], float),
                                      np.array([[1, 3.8], [4, 3.8], [4, 4], [1, 4]], float),
                                      np.array([[1, 1], [1.2, 1], [1.2, 4], [1, 4]], float),
                                      np.array([[3.8, 1], [4, 1], [4, 4], [3.8, 4]], float),
                                      SQUARE + 1.0], 0.0),
    # corners on y = x at decimals: orientations 0 exactly, but beyond the float filter
    "diagonal corners": ((0, 0, 2, 2), [np.array([[a, a], [a + 0.2, a + 0.2], [a, a + 0.2]])
                                        for a in (0.1, 0.9)]
                         + [np.array([[a, a], [a + 0.2, a], [a + 0.2, a + 0.2]])
                            for a in (0.5, 1.3)], 0.0),
    "on the walls": ((0, 0, 3, 3), [SQUARE - 1.0, SQUARE + [1.0, -1.0]], 0.0),
}


@needs_kernel
@pytest.mark.parametrize("name", sorted(DEGENERATE))
def test_grid_build_equals_pairs_build_on_degenerate_maps(name):
    bounds, obstacles, growth = DEGENERATE[name]
    free = build_free_space(bounds, obstacles, growth, disk_sides=8)
    grid, _ = _assert_same_graph(free)
    assert grid.n_edges > 0


@needs_kernel
def test_lattice_exercises_the_exact_fallback():
    # rows of squares: bitangents along the rows pass exactly through other corners
    bounds, obstacles, growth = DEGENERATE["collinear lattice"]
    grid, _ = _assert_same_graph(build_free_space(bounds, obstacles, growth))
    X = grid.nodes
    i, j = np.triu_indices(len(X), 1)
    verdict = grid.tester._walker.classify(X[i], X[j])
    assert np.count_nonzero(verdict == 2) > 0  # passes through vertices: deferred
    assert np.count_nonzero(verdict == 1) > 0 and np.count_nonzero(verdict == 0) > 0


@needs_kernel
def test_diagonal_corners_exercise_the_exact_tangent_test():
    bounds, obstacles, growth = DEGENERATE["diagonal corners"]
    grid, _ = _assert_same_graph(build_free_space(bounds, obstacles, growth))
    _, _, uncertain = tangent_pairs(load_kernel(), grid.nodes, grid.node_prev,
                                    grid.node_next, grid.node_component, 1e-9)
    assert np.count_nonzero(uncertain) > 0
    X = grid.nodes
    i, j = np.triu_indices(len(X), 1)
    assert np.count_nonzero(grid.tester._walker.classify(X[i], X[j]) == 2) > 0
    assert grid.n_edges > 0


@needs_kernel
def test_walker_verdicts_on_hand_made_segments():
    edge_start = np.array([[1.0, 0.0], [1.0, 1.0]])
    edge_end = np.array([[1.0, 1.0], [1.0, 2.0]])
    walker = GridWalker(load_kernel(), build_edge_grid(load_kernel(), edge_start, edge_end))
    P = np.array([[0.0, 0.5], [0.0, 1.0], [0.0, 0.5], [2.0, 3.0], [1.0, 0.0]])
    Q = np.array([[2.0, 0.5], [2.0, 1.0], [0.9, 0.5], [0.0, 3.0], [1.0, 2.0]])
    # crosses; through the shared vertex (1, 1); short of the wall; above it; along it
    assert walker.classify(P, Q).tolist() == [1, 2, 0, 0, 2]


@needs_kernel
def test_segment_tests_from_boundary_points_agree():
    # start/goal on obstacle corners, on edges and free: both testers, GEOS as referee
    bounds, obstacles = random_obstacles(10, 7)
    free = build_free_space(bounds, obstacles, 0.0)
    grid, pairs = _assert_same_graph(free)
    rng = np.random.default_rng(7)
    b = grid.boundary
    on_edge = b.edge_start + 0.5 * (b.edge_end - b.edge_start)  # rounding: some not free
    on_edge = on_edge[shapely.covers(free.region, shapely.points(on_edge))]
    pts = np.vstack([b.pos[::3], on_edge[::3], random_free_points(free.region, bounds, 40, rng)])
    # the testers' contract: each segment leaves both end points into their free wedges
    admits = np.array([grid.point_wedges(tuple(p), "point").admits(pts) for p in pts])
    i, j = np.triu_indices(len(pts), 1)
    keep = np.any(pts[i] != pts[j], axis=1) & admits[i, j] & admits[j, i]
    P, Q = pts[i[keep]], pts[j[keep]]
    ok_grid, ok_pairs = grid.tester.clear(P, Q), pairs.tester.clear(P, Q)
    assert np.array_equal(ok_grid, ok_pairs)
    region = free.region
    shapely.prepare(region)
    covered = shapely.covers(region, shapely.linestrings(np.stack([P, Q], axis=1)))
    assert np.all(covered[ok_grid])  # never accepts a segment leaving the free space
    assert 0 < np.count_nonzero(ok_grid) < len(P)


@needs_kernel
@pytest.mark.parametrize("start, goal, expected", [
    ((1.0, 3.0), (3.0, 1.0), 4.0),  # round a square, not through the touching corner
    ((2.0, 2.0), (0.5, 0.5), 1.0 + np.hypot(1.5, 0.5)),  # from it, along an edge
    ((1.5, 1.0), (2.5, 3.0), None), ((0.0, 0.0), (4.0, 4.0), None),  # edge; walls
    ((2.0, 1.5), (3.0, 2.5), None), ((2.0, 1.0), (3.0, 2.0), None)])
def test_queries_from_the_boundary_agree(start, goal, expected, monkeypatch,
                                         polyline_in_free):
    free = build_free_space((0, 0, 4, 4), [SQUARE, SQUARE + 1.0], 0.0)
    planner = Planner(free)
    assert planner.graph.method == "grid"
    res = planner.query(start, goal)
    assert polyline_in_free(free, res.points)
    with monkeypatch.context() as m:  # no compiler: today's build
        m.setattr(visibility, "load_kernel", lambda: None)
        old = Planner(free)
        assert old.graph.method == "pairs"
        res_old = old.query(start, goal)
    assert res.length_m == res_old.length_m and np.array_equal(res.points, res_old.points)
    if expected is not None:
        assert res.length_m == pytest.approx(expected, rel=1e-12)


def test_unknown_method_is_an_error():
    free = build_free_space((0, 0, 3, 3), [SQUARE], 0.0)
    with pytest.raises(ConfigError, match="visibility method: expected one of auto, grid, "
                                          "pairs, got 'sweep'"):
        VisibilityGraph(free, method="sweep")


def test_without_a_compiler_auto_falls_back_and_grid_is_an_error(monkeypatch):
    monkeypatch.setattr(visibility, "load_kernel", lambda: None)
    free = build_free_space((0, 0, 3, 3), [SQUARE], 0.0)
    assert VisibilityGraph(free).method == "pairs"
    with pytest.raises(ConfigError, match="'grid': needs a C compiler"):
        VisibilityGraph(free, method="grid")
