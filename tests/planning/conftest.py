"""Helpers for the planning tests: brute-force shortest paths and collision checks."""

from __future__ import annotations

import importlib
import math

import numpy as np
import pytest
import shapely
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import LineString

from wmr_opt.planning.smoothing.spline import clean_polyline, polyline_turns


def _brute_force_length(free, start, goal) -> float:
    """Shortest path length by all-pairs visibility over every boundary vertex (GEOS)."""
    region = free.region
    shapely.prepare(region)
    verts = [np.asarray(r.coords)[:-1] for p in free.components
             for r in [p.exterior, *p.interiors]]
    pts = np.vstack([np.asarray(start, float), np.asarray(goal, float), *verts])
    n = len(pts)
    weights = np.zeros((n, n))
    lines = []
    idx = []
    for i in range(n):
        for j in range(i + 1, n):
            if np.any(pts[i] != pts[j]):
                lines.append(LineString([pts[i], pts[j]]))
                idx.append((i, j))
    ok = shapely.covers(region, lines)
    for (i, j), good in zip(idx, ok, strict=True):
        if good:
            weights[i, j] = weights[j, i] = float(np.hypot(*(pts[i] - pts[j])))
    return float(dijkstra(weights, indices=0)[1])


def _zigzag(rng, corners):
    """A polyline of random legs (0.05..1 m) and turns (5..150 degrees, either way)."""
    heading, p = rng.uniform(-math.pi, math.pi), np.zeros(2)
    pts = [p]
    for _ in range(corners + 1):
        p = p + rng.uniform(0.05, 1.0) * np.array([math.cos(heading), math.sin(heading)])
        pts.append(p)
        heading += rng.choice([-1, 1]) * math.radians(rng.uniform(5, 150))
    return clean_polyline(np.array(pts))


def _polyline_in_free(free, points) -> bool:
    region = free.region
    shapely.prepare(region)
    return all(region.covers(LineString([a, b])) for a, b in zip(points[:-1], points[1:],
                                                                 strict=True))


@pytest.fixture(scope="session")
def brute_force_length():
    return _brute_force_length


@pytest.fixture(scope="session")
def polyline_in_free():
    return _polyline_in_free


@pytest.fixture(scope="session")
def zigzag():
    """``zigzag(rng, corners)``: a random polyline of legs and turns (see :func:`_zigzag`)."""
    return _zigzag


def _circle_layouts(rng, count, radii=(0.101, 0.112, 0.125)):
    """Circle-placement layouts of ``count`` random zigzags, at both curvature rates.

    Each zigzag draws its corners and a radius from ``rng`` (in that order); one without
    corner groups or initial centres yields nothing.
    """
    tc = importlib.import_module("wmr_opt.planning.smoothing.tangent_circles")
    for _ in range(count):
        pts = _zigzag(rng, int(rng.integers(1, 7)))
        radius = float(rng.choice(list(radii)))
        groups = tc._corner_groups(pts, radius)
        _lengths, unit, turn = polyline_turns(pts)
        centres0 = tc._initial_centres(pts, groups, unit, radius, 1e-4)
        if centres0 is None or not groups:
            continue
        for rate in (100.0 / 1.3, math.inf):
            yield tc._CircleLayout.of(pts, groups, turn, radius, 1e-4, centres0, rate)


@pytest.fixture(scope="session")
def circle_layouts():
    """``circle_layouts(rng, count, radii=...)``: see :func:`_circle_layouts`."""
    return _circle_layouts
