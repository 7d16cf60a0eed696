"""Seeded random obstacle maps (convex and concave polygons) for tests and benchmarks."""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import MultiPoint, Polygon


def _convex(rng: np.random.Generator, center: np.ndarray, size: float) -> np.ndarray:
    while True:
        pts = center + rng.uniform(-size / 2, size / 2, size=(rng.integers(5, 9), 2))
        hull = MultiPoint(pts).convex_hull
        if isinstance(hull, Polygon) and len(hull.exterior.coords) >= 4:
            return np.asarray(hull.exterior.coords)[:-1]


def _star(rng: np.random.Generator, center: np.ndarray, size: float) -> np.ndarray:
    n = int(rng.integers(5, 9))
    ang = np.sort(rng.uniform(0, 2 * math.pi, n))
    ang += np.linspace(0, 2 * math.pi, n, endpoint=False) - ang  # spread, then jitter
    ang += rng.uniform(-0.25, 0.25, n) * (2 * math.pi / n)
    rad = size / 2 * np.where(np.arange(n) % 2 == 0, 1.0, rng.uniform(0.35, 0.6, n))
    return center + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])


def random_obstacles(n_obstacles: int, seed: int, cell_m: float = 1.0,
                     fill: float = 0.6, concave_fraction: float = 0.5
                     ) -> tuple[tuple[float, float, float, float], list[np.ndarray]]:
    """A seeded random map: ``n_obstacles`` polygons in distinct cells of a square grid.

    Parameters
    ----------
    n_obstacles : int
        Number of obstacles.
    seed : int
        Random seed.
    cell_m : float
        Grid cell size [m]; each obstacle fits in ``fill * cell_m``.
    fill : float
        Obstacle size as a fraction of the cell.
    concave_fraction : float
        Fraction of star-shaped (concave) obstacles; the rest are convex.

    Returns
    -------
    bounds, obstacles
        ``(xmin, ymin, xmax, ymax)`` [m] and the list of ``(k, 2)`` polygons [m].
    """
    rng = np.random.default_rng(seed)
    side = max(2, math.ceil(math.sqrt(n_obstacles * 1.5)))
    cells = rng.choice(side * side, size=n_obstacles, replace=False)
    obstacles = []
    for c in cells:
        center = (np.array([c % side, c // side]) + 0.5) * cell_m
        center = center + rng.uniform(-0.1, 0.1, 2) * cell_m
        size = fill * cell_m * rng.uniform(0.7, 1.0)
        make = _star if rng.random() < concave_fraction else _convex
        obstacles.append(make(rng, center, size))
    pad = max(0.0, 0.6 * fill - 0.4) * cell_m  # large obstacles overhang their cells
    return (-pad, -pad, side * cell_m + pad, side * cell_m + pad), obstacles


def random_free_points(free_region: object, bounds: tuple[float, float, float, float],
                       count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` points drawn uniformly from a free region (rejection sampling).

    Parameters
    ----------
    free_region : shapely geometry
        The free space.
    bounds : tuple of float
        Sampling box [m].
    count : int
        Number of points.
    rng : numpy.random.Generator
        Random source.
    """
    out: list[np.ndarray] = []
    while sum(len(o) for o in out) < count:
        pts = rng.uniform(bounds[:2], bounds[2:], size=(4 * count, 2))
        inside = shapely.contains_xy(free_region, pts[:, 0], pts[:, 1])
        out.append(pts[inside])
    return np.concatenate(out)[:count]
