"""Margin re-plans on the obstacles near a query: the ellipse that holds every short path.

A path from ``s`` to ``g`` no longer than ``U`` lies in the ellipse
``E = {x : |x - s| + |x - g| <= U}`` (triangle inequality). Drop every obstacle that
does not meet ``E``: the free space only grows (a relaxation) and is unchanged inside
``E``. So the shortest path of the cropped free space is no longer than the true one,
and if its length is at most ``U`` it lies in ``E``, where both free spaces agree: it
is the true shortest path (the same length; the same polyline up to exact ties). If
it is longer, ``U`` was too small and the crop is redone with a larger one; if the
crop has no path, neither has the whole map. The graph of a crop holds the few
obstacles along the query, so a re-plan costs milliseconds where the graph of a whole
map of 500 obstacles and a new margin took 0.6 s to build.

:class:`CroppedMargins` grows each obstacle once per margin, when a crop first needs
it, and builds the free space of a crop (:meth:`CroppedMargins.free_space`);
:class:`~wmr_opt.planning.pipeline.MarginPlanners` runs the loop.
"""

from __future__ import annotations

import logging
import math

import numpy as np
import shapely
from shapely.geometry import Point, Polygon, box
from shapely.geometry.polygon import orient as orient_polygon

from wmr_opt.planning.geometry import DEFAULT_DISK_SIDES, FreeSpace, grow_polygon

logger = logging.getLogger(__name__)

#: Sides of the polygon circumscribing the ellipse.
ELLIPSE_SIDES = 32
#: The first bound on the re-planned length: ``FIRST_RATIO`` times the straight
#: distance plus ``FIRST_GROWTHS`` times the obstacles' growth (a detour round one
#: obstacle is about its size); each retry multiplies the excess over the straight
#: distance by ``RETRY_FACTOR`` and takes at least ``RETRY_RATIO`` times the length
#: the crop found. Measured on bench_smoothing's 500-obstacle map (400 re-plans at 4
#: margins): 7.6 ms per re-plan on average and 10 retries, against 12.3 ms and none
#: with 1.01 and 4 growths (a wider crop) and 9 ms and 133 retries with 1.001 and 1.
FIRST_RATIO = 1.002
FIRST_GROWTHS = 2.0
RETRY_FACTOR = 4.0
RETRY_RATIO = 1.01


def ellipse_polygon(start: tuple[float, float], goal: tuple[float, float], bound_m: float,
                    sides: int = ELLIPSE_SIDES) -> Polygon:
    """A convex polygon containing every path from ``start`` to ``goal`` of length <= bound.

    Parameters
    ----------
    start, goal : tuple of float
        The ellipse's foci [m].
    bound_m : float
        The length bound ``U`` [m], at least the foci's distance.
    sides : int
        Sides of the polygon (the affine image of a regular polygon circumscribing
        the unit circle, so it circumscribes the ellipse).

    Returns
    -------
    shapely.Polygon
        The polygon [m].
    """
    s, g = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    dist = float(np.hypot(*(g - s)))
    a = 0.5 * max(bound_m, dist)
    b = math.sqrt(max(a * a - 0.25 * dist * dist, 0.0))
    u = (g - s) / dist if dist > 0.0 else np.array([1.0, 0.0])
    v = np.array([-u[1], u[0]])
    t = 2.0 * math.pi * np.arange(sides) / sides
    scale = (1.0 + 1e-9) / math.cos(math.pi / sides)  # and a rounding's worth more
    pts = (0.5 * (s + g) + (scale * a * np.cos(t))[:, None] * u
           + (scale * max(b, 1e-9) * np.sin(t))[:, None] * v)
    return Polygon(pts)


def first_bound(start: tuple[float, float], goal: tuple[float, float],
                growth_m: float) -> float:
    """The first length bound ``U`` of a crop [m] (see :data:`FIRST_RATIO`)."""
    return FIRST_RATIO * math.dist(start, goal) + FIRST_GROWTHS * growth_m


def next_bound(start: tuple[float, float], goal: tuple[float, float], bound_m: float,
               found_m: float) -> float:
    """The bound after a crop's path of length ``found_m`` exceeded ``bound_m`` [m]."""
    dist = math.dist(start, goal)
    return max(dist + RETRY_FACTOR * (bound_m - dist), RETRY_RATIO * found_m)


class CroppedMargins:
    """The obstacles of a free space grown by margins, one at a time, for crops.

    Parameters
    ----------
    free : FreeSpace
        The original free space.
    disk_sides : int
        Sides of the polygon circumscribing the growth disk.
    """

    def __init__(self, free: FreeSpace, disk_sides: int = DEFAULT_DISK_SIDES) -> None:
        self.free = free
        self.disk_sides = disk_sides
        self._tree = shapely.STRtree(list(free.raw))
        self._grown: dict[tuple[float, int], Polygon] = {}

    @property
    def n_obstacles(self) -> int:
        """Number of (clipped) obstacles of the free space."""
        return len(self.free.raw)

    def select(self, margin_m: float, start: tuple[float, float], goal: tuple[float, float],
               bound_m: float) -> np.ndarray:
        """Indices (sorted) of the obstacles whose growth by ``margin_m`` may meet the crop.

        The crop is the ellipse of ``bound_m`` [m] and the polygons of the disks of
        radius ``2 margin_m`` round ``start`` and ``goal`` (where the original free
        space is kept, see :func:`~wmr_opt.planning.geometry.with_margin`, which
        buffers the points the same way). An obstacle grown
        by the circumscribed disk polygon lies within ``growth / cos(pi / sides)`` of
        itself, so one farther than that from the crop cannot meet it.
        """
        growth = self.free.growth_m + margin_m
        zone = shapely.union_all([ellipse_polygon(start, goal, bound_m),
                                  Point(start).buffer(2.0 * margin_m),
                                  Point(goal).buffer(2.0 * margin_m)])
        reach = growth / math.cos(math.pi / self.disk_sides) * (1.0 + 1e-9) + 1e-12
        idx = self._tree.query(zone, predicate="dwithin", distance=reach)
        return np.sort(np.asarray(idx, dtype=int))

    def grown(self, margin_m: float, index: int) -> Polygon:
        """Obstacle ``index`` grown by the free space's growth plus ``margin_m`` (once)."""
        key = (margin_m, index)
        if key not in self._grown:
            self._grown[key] = grow_polygon(self.free.raw[index],
                                            self.free.growth_m + margin_m, self.disk_sides)
        return self._grown[key]

    def free_space(self, margin_m: float, index: np.ndarray,
                   keep_points: tuple = ()) -> FreeSpace:
        """The free space of the obstacles ``index`` grown by ``margin_m`` more.

        As :func:`~wmr_opt.planning.geometry.with_margin` on those obstacles alone:
        the walls grown likewise, and near each of ``keep_points`` the original free
        space (of the same obstacles) kept within ``2 margin_m``.

        Parameters
        ----------
        margin_m : float
            Extra growth [m], > 0.
        index : numpy.ndarray
            The obstacles kept (from :meth:`select`).
        keep_points : tuple of (float, float)
            Points round which the original free space is kept [m].

        Returns
        -------
        FreeSpace
            The cropped free space (no components when the walls leave no room).
        """
        free = self.free
        growth = free.growth_m + margin_m
        grown = tuple(self.grown(margin_m, int(i)) for i in index)
        raw = tuple(free.raw[int(i)] for i in index)
        which = tuple(free.obstacle_of(int(i)) for i in index)
        xmin, ymin, xmax, ymax = free.bounds
        if xmax - xmin <= 2 * growth or ymax - ymin <= 2 * growth:
            return FreeSpace(free.bounds, growth, raw, grown, Polygon(), (), which)
        blocked = shapely.union_all(list(grown)) if grown else Polygon()
        inner = box(xmin + growth, ymin + growth, xmax - growth, ymax - growth)
        region = inner.difference(blocked) if grown else inner
        if keep_points:
            g0 = free.growth_m
            inner0 = box(xmin + g0, ymin + g0, xmax - g0, ymax - g0)
            original = inner0.difference(shapely.union_all([free.grown[int(i)]
                                                            for i in index])) \
                if len(index) else inner0
            disks = shapely.union_all([Point(p).buffer(2 * margin_m) for p in keep_points])
            region = shapely.union_all([region, original.intersection(disks)])
        parts = [p for p in shapely.get_parts(region) if isinstance(p, Polygon) and p.area > 0]
        components = tuple(orient_polygon(shapely.normalize(p), 1.0) for p in parts)
        return FreeSpace(free.bounds, growth, raw, grown, blocked, components, which)
