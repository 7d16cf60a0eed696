"""Margin re-plans on a crop of the map give the whole map's shortest paths."""

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point

from wmr_opt.planning import cropped
from wmr_opt.planning.cropped import ellipse_polygon
from wmr_opt.planning.geometry import build_free_space
from wmr_opt.planning.maps import random_free_points, random_obstacles
from wmr_opt.planning.pipeline import MarginPlanners


def _square(x, y, h):
    return np.array([[x - h, y - h], [x + h, y - h], [x + h, y + h], [x - h, y + h]])


def _far_squares(count=12):
    """Small obstacles far from the test's query, so a crop holds few of the map's."""
    return [_square(30.0 + 1.5 * k, 2.0, 0.2) for k in range(count)]


def test_ellipse_polygon_contains_the_ellipse():
    s, g, bound = (0.3, -1.0), (4.0, 2.5), 6.1
    poly = ellipse_polygon(s, g, bound)
    c = 0.5 * math.dist(s, g)
    a = 0.5 * bound
    b = math.sqrt(a * a - c * c)
    u = (np.array(g) - s) / (2 * c)
    v = np.array([-u[1], u[0]])
    t = np.linspace(0.0, 2 * math.pi, 2001)
    ring = 0.5 * (np.array(s) + g) + a * np.cos(t)[:, None] * u + b * np.sin(t)[:, None] * v
    assert np.all(shapely.covers(poly, shapely.points(ring)))
    sums = np.hypot(*(ring - s).T) + np.hypot(*(ring - g).T)
    np.testing.assert_allclose(sums, bound, rtol=1e-12)  # the points are on the ellipse
    # and it is tight: its area is within 1 % of the ellipse's
    assert poly.area < 1.01 * math.pi * a * b
    # a degenerate bound (the straight distance) is a thin polygon round the segment
    assert ellipse_polygon(s, g, 0.5 * c).covers(LineString([s, g]))


@pytest.mark.parametrize("seed", [3, 11])
def test_cropped_replans_equal_the_whole_maps(seed):
    bounds, obstacles = random_obstacles(60, seed)
    far = (bounds[0] - 5, bounds[1] - 5, bounds[2] + 5, bounds[3] + 5)
    free = build_free_space(far, obstacles, 0.05, 8)
    pts = random_free_points(free.region, bounds, 24, np.random.default_rng(seed))
    near = [tuple(free.grown[k].exterior.coords[0]) for k in range(3)]  # keep points
    queries = [(tuple(pts[2 * k]), tuple(pts[2 * k + 1])) for k in range(12)]
    queries += [(near[k], tuple(pts[k])) for k in range(3)]
    planners = MarginPlanners(free, 8)
    whole = MarginPlanners(free, 8)
    used_crop = 0
    for margin in (0.0004, 0.0128, 0.2048):
        for s, g in queries:
            got = planners.replan(margin, s, g)
            ref = whole._whole_map_replan(margin, s, g)
            assert (got is None) == (ref is None), (margin, s, g)
            if got is not None:
                np.testing.assert_array_equal(got, ref)
        used_crop += margin not in planners._planners
    assert used_crop >= 2  # most margins never built the whole map's graph


def test_a_crop_too_short_is_redone_larger(caplog, brute_force_length):
    # a wall across the straight line: the detour is 50 % longer than the distance
    wall = np.array([[4.9, 0.5], [5.1, 0.5], [5.1, 9.0], [4.9, 9.0]])
    free = build_free_space((0.0, 0.0, 50.0, 10.0), [wall, *_far_squares()], 0.05, 8)
    s, g = (1.0, 5.0), (9.0, 5.0)
    planners = MarginPlanners(free, 8)
    with caplog.at_level("DEBUG", logger="wmr_opt.planning.margins"):
        got = planners.replan(0.01, s, g)
    assert "a larger crop" in caplog.text
    assert 0.01 not in planners._planners  # answered by crops
    ref = MarginPlanners(free, 8)._whole_map_replan(0.01, s, g)
    np.testing.assert_array_equal(got, ref)
    length = float(np.sum(np.hypot(*np.diff(got, axis=0).T)))
    grown = build_free_space((0.0, 0.0, 50.0, 10.0), [wall, *_far_squares()], 0.06, 8)
    assert length == pytest.approx(brute_force_length(grown, s, g), rel=1e-9)
    assert length > 1.4 * math.dist(s, g)


def test_no_path_on_the_crop_means_none_on_the_map():
    # the goal in a closed pocket of four bars: no path at any margin
    bars = [np.array([[4.0, 4.0], [6.0, 4.0], [6.0, 4.2], [4.0, 4.2]]),
            np.array([[4.0, 5.8], [6.0, 5.8], [6.0, 6.0], [4.0, 6.0]]),
            np.array([[4.0, 4.0], [4.2, 4.0], [4.2, 6.0], [4.0, 6.0]]),
            np.array([[5.8, 4.0], [6.0, 4.0], [6.0, 6.0], [5.8, 6.0]])]
    free = build_free_space((0.0, 0.0, 50.0, 10.0), [*bars, *_far_squares()], 0.05, 8)
    planners = MarginPlanners(free, 8)
    assert planners.replan(0.01, (1.0, 1.0), (5.0, 5.0)) is None
    assert MarginPlanners(free, 8)._whole_map_replan(0.01, (1.0, 1.0), (5.0, 5.0)) is None
    assert 0.01 not in planners._planners


def test_a_crop_holding_most_of_the_map_uses_the_whole_maps_graph():
    squares = [_square(2.0 + 2.0 * k, 5.0 + (0.5 if k % 2 else -0.5), 0.3) for k in range(4)]
    free = build_free_space((0.0, 0.0, 12.0, 10.0), squares, 0.05, 8)
    planners = MarginPlanners(free, 8)
    got = planners.replan(0.02, (0.5, 5.0), (11.5, 5.0))
    assert 0.02 in planners._planners  # every obstacle is along the query
    assert got is not None and not any(Point(p).within(q) for p in got[1:-1]
                                       for q in free.grown)


def test_select_keeps_every_obstacle_that_meets_the_crop():
    bounds, obstacles = random_obstacles(80, 4)
    free = build_free_space(bounds, obstacles, 0.05, 8)
    crops = cropped.CroppedMargins(free, 8)
    s, g, margin = (1.0, 1.0), (7.0, 6.0), 0.03
    bound = 1.05 * math.dist(s, g)
    zone = shapely.union_all([ellipse_polygon(s, g, bound), Point(s).buffer(2 * margin),
                              Point(g).buffer(2 * margin)])
    index = set(crops.select(margin, s, g, bound).tolist())
    meets = {i for i in range(len(free.raw)) if crops.grown(margin, i).intersects(zone)}
    assert meets <= index
    assert len(index) < len(free.raw)  # and it is a crop


def test_a_crop_asked_again_reuses_its_graph(monkeypatch):
    from wmr_opt.planning import margins

    bounds, obstacles = random_obstacles(60, 7)
    free = build_free_space((bounds[0] - 5, bounds[1] - 5, bounds[2] + 5, bounds[3] + 5),
                            obstacles, 0.05, 8)
    pts = random_free_points(free.region, bounds, 2, np.random.default_rng(7))
    built = []

    class Counting(margins.Planner):
        def __init__(self, *args, **kwargs):
            built.append(1)
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(margins, "Planner", Counting)
    planners = MarginPlanners(free, 8)
    first = planners.replan(0.01, tuple(pts[0]), tuple(pts[1]))
    assert len(built) >= 1
    built.clear()
    again = planners.replan(0.01, tuple(pts[0]), tuple(pts[1]))
    assert built == []
    np.testing.assert_array_equal(first, again)


def test_lengths_at_other_margins_bound_the_next_crop(caplog):
    # the wall map: the first crop at a margin is too short, a known length is not
    wall = np.array([[4.9, 0.5], [5.1, 0.5], [5.1, 9.0], [4.9, 9.0]])
    free = build_free_space((0.0, 0.0, 50.0, 10.0), [wall, *_far_squares()], 0.05, 8)
    s, g = (1.0, 5.0), (9.0, 5.0)
    planners = MarginPlanners(free, 8)
    whole = MarginPlanners(free, 8)
    with caplog.at_level("DEBUG", logger="wmr_opt.planning.margins"):
        first = planners.replan(0.04, s, g)
        assert "a larger crop" in caplog.text
        caplog.clear()
        for margin in (0.01, 0.02, 0.05):  # below: bounded by 0.04's; above: its + excess
            got = planners.replan(margin, s, g)
            np.testing.assert_array_equal(got, whole._whole_map_replan(margin, s, g))
        assert "a larger crop" not in caplog.text
    again = planners.replan(0.04, s, g)  # the same call: the same polyline, a copy
    np.testing.assert_array_equal(again, first)
    again[0] = (-1.0, -1.0)
    assert np.array_equal(planners.replan(0.04, s, g)[0], s)
