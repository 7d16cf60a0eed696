"""The fast checks and objective of the smoother against their brute-force references.

The fast versions must return the very same numbers (not just close ones): the circle
placement's optimiser is steered by the objective's values bit for bit, and the
smoother's choices by the checks.
"""

import importlib
import math

import numpy as np
import pytest
import shapely

from wmr_opt.planning.geometry import build_free_space
from wmr_opt.planning.maps import random_free_points, random_obstacles
from wmr_opt.planning.search import Planner
from wmr_opt.planning.smoothing import check_path, cubic_spline, smooth
from wmr_opt.planning.smoothing.chain_batch import BatchLengths
from wmr_opt.planning.smoothing.clearance import (
    brute_force_min_signed_clearance,
    min_signed_clearance,
)
from wmr_opt.planning.smoothing.verify import _derivatives

tc = importlib.import_module("wmr_opt.planning.smoothing.tangent_circles")
verify = importlib.import_module("wmr_opt.planning.smoothing.verify")

ATTACH = [(False, False), (True, False), (False, True), (True, True)]


def random_map(n, seed):
    bounds, obstacles = random_obstacles(n, seed)
    far = (bounds[0] - 5.0, bounds[1] - 5.0, bounds[2] + 5.0, bounds[3] + 5.0)
    free = build_free_space(far, obstacles, 0.05, 8)
    return bounds, free


def map_points_planner(seed):
    """A random map of 40 obstacles, 24 free points on it and its planner."""
    bounds, free = random_map(40, seed)
    region = free.region
    shapely.prepare(region)
    pts = random_free_points(region, bounds, 24, np.random.default_rng(seed))
    return free, pts, Planner(free)


def reference_length(layout, x, attach, lead, proxy):
    try:
        res = layout.chain(x, attach, lead, proxy=proxy)
    except tc._BackwardArcError as err:
        return ("backward", err.index)
    return None if res is None else res[0]


def fast_length(layout, x, attach, lead, proxy):
    try:
        return layout.scalar_length(x, attach, lead, proxy=proxy)
    except tc._BackwardArcError as err:  # indexed among the unattached circles
        return ("backward", err.index + (1 if attach[0] else 0))


def test_vecdot_is_the_kernel_of_a_two_vector_dot():
    rng = np.random.default_rng(3)
    v = rng.normal(size=(5000, 2)) * rng.uniform(1e-3, 30.0, size=(5000, 1))
    assert np.array_equal(np.vecdot(v, v), np.array([float(a @ a) for a in v]))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_scalar_chain_length_is_bit_identical_to_the_built_chain(seed, circle_layouts):
    rng = np.random.default_rng(seed)
    kinds = {"value": 0, "none": 0, "backward": 0, "backward, attached": 0}
    for layout in circle_layouts(rng, 6):
        for attach in ATTACH:
            for lead in (None, (float(rng.uniform(-3, 3)), 1.0), (0.5, -1.0)):
                x0 = layout.initial(attach)
                for scale in (0.0, 1e-7, 1e-3, 3e-2):
                    x = x0 + rng.normal(size=len(x0)) * scale
                    for proxy in (True, False):
                        want = reference_length(layout, x, attach, lead, proxy)
                        got = fast_length(layout, x, attach, lead, proxy)
                        assert got == want, (attach, lead, proxy, scale)
                        kinds["value" if isinstance(want, float) else
                              "none" if want is None else
                              "backward" if not attach[0] else "backward, attached"] += 1
    # the cases are exercised, a backward arc after an attached first circle among them
    assert kinds["value"] > 100 and kinds["none"] > 0 and kinds["backward, attached"] > 0


@pytest.mark.parametrize("seed", [0, 1])
def test_batched_lengths_equal_the_scalar_ones(seed, circle_layouts):
    rng = np.random.default_rng(seed + 10)
    failed = exists = 0
    for layout in circle_layouts(rng, 5, (0.101, 0.125)):
        for attach in ATTACH:
            for lead in (None, (float(rng.uniform(-3, 3)), -1.0)):
                x0 = layout.initial(attach)
                for proxy in (True, False):
                    xs = x0 + rng.normal(size=(12, len(x0))) \
                        * rng.choice([0.0, 1e-8, 1e-3, 3e-2], size=(12, 1))
                    want = [layout.length(x, attach, lead, proxy) for x in xs]
                    got = BatchLengths(layout, attach, lead, proxy)(None, list(xs))
                    assert [float(g[0]) for g in got] == want, (attach, lead, proxy)
                    failed += sum(w == 1e6 for w in want)
                    exists += sum(w != 1e6 for w in want)
    assert failed > 0 and exists > 100


@pytest.mark.parametrize("seed", [4, 5])
def test_pruned_clearance_equals_measuring_every_sample(seed):
    free, pts, planner = map_points_planner(seed)
    outside = 0
    for k in range(12):
        a, b = pts[2 * k], pts[2 * k + 1]
        for path in (cubic_spline(planner.query(tuple(a), tuple(b)).points),
                     cubic_spline(np.array([a, b]))):  # straight: crosses obstacles
            s = np.linspace(0.0, path.length_m, max(16, int(path.length_m / 0.002) + 1))
            samples = path.evaluate(s)[0]
            covered = shapely.covers(free.region, shapely.points(samples))
            outside += int(not covered.all())
            want = brute_force_min_signed_clearance(free, samples, covered)
            for stride in (1, 3, 4, 16, 64, 256):
                assert min_signed_clearance(free, samples, covered, stride) == want
    assert outside > 0


def test_point_intersection_is_point_cover_on_the_boundary():
    _bounds, free = random_map(20, 7)
    region = free.region
    shapely.prepare(region)
    rings = [np.asarray(r.coords) for p in free.components for r in [p.exterior, *p.interiors]]
    vertices = np.concatenate(rings)
    mids = np.concatenate([(r[:-1] + r[1:]) / 2 for r in rings])
    rng = np.random.default_rng(7)
    near = mids + rng.normal(scale=1e-9, size=mids.shape)
    for pts in (vertices, mids, near):
        assert np.array_equal(shapely.intersects_xy(region, pts[:, 0], pts[:, 1]),
                              shapely.covers(region, shapely.points(pts)))


def test_selected_derivatives_equal_evaluate():
    path = cubic_spline(np.array([[0.0, 0.0], [1.0, 0.5], [1.5, 2.0], [3.0, 2.0]]))
    s = np.linspace(-0.1, path.length_m + 0.1, 777)
    full = path.evaluate(s)
    for orders in ((0,), (1, 2), (1, 2, 3)):
        for k, d in zip(orders, _derivatives(path, s, orders), strict=True):
            assert np.array_equal(d, full[k])


def _reference_check(monkeypatch):
    """Patch the brute-force clearance and the piece-built objective (unbatched) back in."""
    monkeypatch.setattr(verify, "min_signed_clearance",
                        lambda free, pts, covered: brute_force_min_signed_clearance(
                            free, pts, covered))

    def built_length(self, x, attach, lead, proxy=False):
        res = reference_length(self, x, attach, lead, proxy)
        return 1e6 if res is None or isinstance(res, tuple) else res

    monkeypatch.setattr(tc._CircleLayout, "length", built_length)
    monkeypatch.setattr(tc, "BatchLengths", lambda *args: map)  # gradients point by point


def test_smoothing_is_unchanged_by_the_fast_paths(monkeypatch):
    bounds, free = random_map(30, 11)
    region = free.region
    shapely.prepare(region)
    rng = np.random.default_rng(11)
    pts = random_free_points(region, bounds, 12, rng)
    planner = Planner(free)
    queries = [planner.query(tuple(pts[2 * k]), tuple(pts[2 * k + 1])).points
               for k in range(6)]
    fast = [smooth(q, free, max_curvature_rate_per_m2=100.0) for q in queries]
    with monkeypatch.context() as m:
        _reference_check(m)
        slow = [smooth(q, free, max_curvature_rate_per_m2=100.0) for q in queries]
    assert {f.method for f in fast} & {"circles"}  # the tangent circles are exercised
    for f, r in zip(fast, slow, strict=True):
        assert f.method == r.method and f.margin_m == r.margin_m
        assert f.check == r.check
        s = np.linspace(0.0, r.path.length_m, 500)
        assert np.array_equal(f.path.evaluate(s)[0], r.path.evaluate(s)[0])


def test_check_path_reports_the_depth_outside():
    _bounds, free = random_map(20, 2)
    a = np.asarray(free.raw[0].centroid.coords[0]) - [1.0, 0.0]
    path = cubic_spline(np.array([a, a + [2.0, 0.0]]))  # through obstacle 0's centre
    check = check_path(path, free)
    s = np.linspace(0.0, path.length_m, max(16, math.ceil(path.length_m / 0.002) + 1))
    samples = path.evaluate(s)[0]
    covered = shapely.covers(free.region, shapely.points(samples))
    assert not check.collision_free
    assert check.min_clearance_m == brute_force_min_signed_clearance(free, samples, covered)
    assert check.min_clearance_m < -0.05


def _separate_check(path, free):
    """check_path as measured before its samples were shared: every sample's cover, the
    curvature maximum and the profile each on their own stations."""
    n = max(16, math.ceil(path.length_m / 0.002) + 1)
    samples = path.evaluate(np.linspace(0.0, path.length_m, n))[0]
    inside = bool(free.region.covers(shapely.LineString(samples)))
    covered = shapely.covers(free.region, shapely.points(samples))
    clearance = brute_force_min_signed_clearance(free, samples, covered)
    fine = np.linspace(0.0, path.length_m, max(61, math.ceil(path.length_m / 0.0005) + 1))
    signed, rate = verify.curvature_profile(path, fine)
    return inside, min(clearance, 0.0) if not inside else clearance, \
        verify.max_curvature(path, 0.0005), np.max(np.abs(rate)), \
        np.max(np.abs(np.diff(signed)))


@pytest.mark.parametrize("seed", [3, 8])
def test_check_path_and_the_quick_collision_test_equal_separate_measurements(seed):
    free, pts, planner = map_points_planner(seed)
    kinds = set()
    for k in range(12):
        a, b = pts[2 * k], pts[2 * k + 1]
        smoothed = smooth(planner.query(tuple(a), tuple(b)).points, free,
                          max_curvature_rate_per_m2=100.0).path
        for path in (smoothed, cubic_spline(np.array([a, b]))):  # the line may collide
            check = check_path(path, free)
            inside, clearance, kappa, rate, jump = _separate_check(path, free)
            kinds.add(inside)
            assert verify.leaves_free_space(path, free) is (not inside)
            assert check.collision_free is inside
            assert check.min_clearance_m == clearance
            assert check.max_curvature_per_m == kappa  # the same stations, bit for bit
            assert check.max_curvature_rate_per_m2 == rate
            assert check.max_curvature_jump_per_m == jump
    assert kinds == {True, False}
