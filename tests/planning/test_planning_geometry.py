import math

import numpy as np
import pytest
import shapely
from shapely.geometry import Point, Polygon

from wmr_opt.errors import ConfigError, GeometryError
from wmr_opt.planning.geometry import (
    build_free_space,
    disk_polygon,
    grow_polygon,
    load_map,
    map_from_dict,
    validate_polygon,
)

SQUARE = np.array([[1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0]])


def test_validate_accepts_both_orientations_repeats_and_collinear():
    cw = SQUARE[::-1]
    with_repeats = np.array([[1, 1], [1, 1], [1.5, 1], [2, 1], [2, 2], [1, 2], [1, 1]], float)
    for pts in (SQUARE, cw, with_repeats):
        poly = validate_polygon(pts, 0, (0, 0, 3, 3))
        assert poly.exterior.is_ccw
        assert poly.area == pytest.approx(1.0)


@pytest.mark.parametrize("pts, words", [
    (np.array([[0, 0], [1, 1], [1, 0], [0, 1]], float), "not simple"),
    (np.array([[0, 0], [1, 0], [0, 0]], float), "at least 3 distinct"),
    (np.array([[0, 0], [1, 0], [2, 0]], float), "zero area"),
    (np.array([[0, 0], [1, 0], [np.nan, 1]], float), "non-finite"),
    (np.array([[2, 2], [4, 2], [4, 4]], float), "not inside the bounds"),
])
def test_validate_rejects_and_names_the_polygon(pts, words):
    with pytest.raises(GeometryError, match=rf"obstacle 7: .*{words}"):
        validate_polygon(pts, 7, (0, 0, 3, 3))


def test_disk_polygon_circumscribes_the_disk():
    for sides in (3, 8, 16):
        verts = disk_polygon(0.2, sides)
        poly = Polygon(verts)
        # every edge is tangent: distance from the centre to the boundary is the radius
        assert poly.exterior.distance(Point(0, 0)) == pytest.approx(0.2, rel=1e-12)
        assert poly.covers(Point(0, 0).buffer(0.2 * (1 - 1e-9), quad_segs=64))


@pytest.mark.parametrize("sides", [8, 16])
def test_growth_contains_exact_minkowski_sum_and_is_tight(sides):
    concave = validate_polygon(np.array([[0, 0], [2, 0], [2, 2], [1.5, 2], [1.5, 0.5],
                                         [0.5, 0.5], [0.5, 2], [0, 2]], float), 0)
    r = 0.1
    grown = grow_polygon(concave, r, sides)
    exact = concave.buffer(r * (1 - 1e-9), quad_segs=128)  # inscribed in the true sum
    assert grown.covers(exact)
    # never more than the circumscribed-polygon overshoot
    assert grown.difference(concave.buffer(r / math.cos(math.pi / sides) * (1 + 1e-9),
                                           quad_segs=128)).area < 1e-12


def test_touching_and_overlapping_grown_obstacles_are_united():
    a = SQUARE
    b = SQUARE + [1.0, 0.0]  # shares an edge
    c = SQUARE + [0.5, 1.15]  # 0.15 m gap: overlaps a after growth by 0.1 m
    free = build_free_space((0, 0, 5, 5), [a, b, c], growth_m=0.1)
    assert len(free.components) == 1
    assert isinstance(free.blocked, Polygon)


def test_walls_grow_and_pockets_are_components():
    square = np.array([[1, 1], [4, 1], [4, 4], [1, 4]], float)
    free = build_free_space((0, 0, 5, 5), [square], growth_m=0.2)
    xmin, ymin, xmax, ymax = free.region.bounds
    assert (xmin, ymin, xmax, ymax) == pytest.approx((0.2, 0.2, 4.8, 4.8))
    # a closed ring of four bars encloses a pocket: two free components
    bars = [np.array([[1, 1], [4, 1], [4, 1.2], [1, 1.2]], float),
            np.array([[1, 3.8], [4, 3.8], [4, 4], [1, 4]], float),
            np.array([[1, 1], [1.2, 1], [1.2, 4], [1, 4]], float),
            np.array([[3.8, 1], [4, 1], [4, 4], [3.8, 4]], float)]
    free = build_free_space((0, 0, 5, 5), bars, growth_m=0.05)
    assert len(free.components) == 2
    assert free.component_of((2.5, 2.5)) != free.component_of((0.5, 0.5))


def test_check_point_names_obstacle_band_and_walls():
    free = build_free_space((0, 0, 3, 3), [SQUARE], growth_m=0.2)
    with pytest.raises(GeometryError, match=r"start \(1\.5, 1\.5\) lies inside obstacle 0"):
        free.check_point((1.5, 1.5), "start")
    with pytest.raises(GeometryError, match=r"goal .* inside grown obstacle 0 .*0\.2 m"):
        free.check_point((2.1, 1.5), "goal")
    with pytest.raises(GeometryError, match="outside the free bounds"):
        free.check_point((0.1, 1.5), "goal")
    # exactly on the grown boundary (an axis-aligned edge of the grown square) is valid
    assert free.check_point((2.2, 1.5), "goal") == 0


def test_map_from_dict_checks_keys_and_types(tmp_path):
    good = {"bounds": [0, 0, 3, 3], "obstacles": [SQUARE.tolist()], "start": [0.5, 0.5],
            "goal": [2.5, 2.5], "robot_radius_m": 0.1, "start_heading_deg": 90}
    m = map_from_dict(good)
    assert m.growth_m == pytest.approx(0.1)
    assert m.start_heading_rad == pytest.approx(math.pi / 2)
    with pytest.raises(ConfigError, match="unknown key.*robot_radius"):
        map_from_dict({**good, "robot_radius": 0.1})
    with pytest.raises(ConfigError, match=r"^goal: required key is missing"):
        map_from_dict({k: v for k, v in good.items() if k != "goal"})
    with pytest.raises(ConfigError, match=r"obstacles\[0\]\[1\]"):
        map_from_dict({**good, "obstacles": [[[0, 0], "x", [1, 1]]]})
    with pytest.raises(ConfigError, match="clearance_m"):
        map_from_dict({**good, "clearance_m": -1})
    path = tmp_path / "m.toml"
    path.write_text('bounds = [0, 0, 2, 2]\nobstacles = []\nstart = [0.5, 0.5]\n'
                    'goal = [1.5, 1.5]\n')
    assert load_map(path).bounds == (0.0, 0.0, 2.0, 2.0)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ConfigError, match="not valid JSON"):
        load_map(bad)


def test_growth_zero_keeps_polygons():
    free = build_free_space((0, 0, 3, 3), [SQUARE], growth_m=0.0)
    assert shapely.equals(free.grown[0], Polygon(SQUARE))


def test_obstacles_crossing_or_touching_the_bounds_are_clipped_not_rejected():
    # a shelf on the left wall drawn across it, a U crossing the top wall twice (two
    # parts), a block touching the right wall from inside, one wholly outside
    shelf = np.array([[-0.5, 1.0], [1.0, 1.0], [1.0, 1.5], [-0.5, 1.5]], float)
    u_shape = np.array([[2.0, 2.5], [2.2, 2.5], [2.2, 3.3], [2.6, 3.3], [2.6, 2.5],
                        [2.8, 2.5], [2.8, 3.5], [2.0, 3.5]], float)
    touching = np.array([[2.5, 0.5], [3.0, 0.5], [3.0, 1.0], [2.5, 1.0]], float)
    outside = np.array([[4.0, 0.0], [5.0, 0.0], [5.0, 1.0]], float)
    free = build_free_space((0, 0, 3, 3), [shelf, u_shape, touching, outside], 0.0)
    assert free.obstacle_index == (0, 1, 1, 2)
    assert free.raw[0].equals(Polygon([(0, 1), (1, 1), (1, 1.5), (0, 1.5)]))
    assert [p.area for p in free.raw[1:3]] == pytest.approx([0.1, 0.1])  # the two legs
    assert all(p.exterior.is_ccw for p in free.raw)
    assert free.raw[3].area == pytest.approx(0.25)
    with pytest.raises(GeometryError, match=r"start \(0\.5, 1\.2\) lies inside obstacle 0"):
        free.check_point((0.5, 1.2), "start")
    with pytest.raises(GeometryError, match=r"goal \(2\.1, 2\.9\) lies inside obstacle 1"):
        free.check_point((2.1, 2.9), "goal")
    assert free.check_point((0.5, 0.5), "start") >= 0
