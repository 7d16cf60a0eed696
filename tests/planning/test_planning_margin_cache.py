"""The grown obstacles of a margin are computed once and give the same free space."""

import numpy as np
import pytest

from wmr_opt.planning import cropped
from wmr_opt.planning.geometry import build_free_space, grown_obstacles, with_margin
from wmr_opt.planning.maps import random_free_points, random_obstacles
from wmr_opt.planning.pipeline import MarginPlanners


def _free():
    bounds, obstacles = random_obstacles(30, 5)
    far = (bounds[0] - 5, bounds[1] - 5, bounds[2] + 5, bounds[3] + 5)
    return bounds, build_free_space(far, obstacles, 0.05, 8)


def _same(a, b):
    assert len(a.components) == len(b.components)
    for p, q in zip(a.components, b.components, strict=True):
        assert p.equals_exact(q, 0.0)
    assert a.growth_m == b.growth_m and len(a.grown) == len(b.grown)


def test_with_margin_from_cached_obstacles_equals_growing_them_again():
    bounds, free = _free()
    pts = random_free_points(free.region, bounds, 4, np.random.default_rng(1))
    cached = grown_obstacles(free, 0.02)
    for keep in ((), (tuple(pts[0]), tuple(pts[1]))):
        _same(with_margin(free, 0.02, keep, cached=cached), with_margin(free, 0.02, keep))
    with pytest.raises(ValueError, match="0.03 m"):
        with_margin(free, 0.03, cached=cached)


def test_margin_planners_grow_each_obstacle_once_per_margin(monkeypatch):
    bounds, free = _free()
    calls = []
    real = cropped.grow_polygon
    monkeypatch.setattr(cropped, "grow_polygon",
                        lambda poly, *a, **k: calls.append(id(poly)) or real(poly, *a, **k))
    planners = MarginPlanners(free, 8)
    # points next to an obstacle: closer than the margin, so each re-plan keeps the
    # original free space around them
    near = [tuple(free.grown[k].exterior.coords[0]) for k in range(4)]
    goal = tuple(random_free_points(free.region, bounds, 1, np.random.default_rng(2))[0])
    reference = [MarginPlanners(free, 8)._whole_map_replan(0.04, s, goal) for s in near]
    calls.clear()
    got = [planners.replan(0.04, s, goal) for s in near]
    # the crops grow the obstacles they need, each once for the margin, not per query
    assert 0 < len(calls) == len(set(calls)) <= len(free.raw)
    calls.clear()
    again = [planners.replan(0.04, s, goal) for s in near]
    assert calls == []
    for a, b, c in zip(got, reference, again, strict=True):
        assert (a is None) == (b is None) == (c is None)
        if a is not None:
            assert np.array_equal(a, b) and np.array_equal(a, c)
    assert any(a is not None for a in got)
