"""Shortest polylines on the free space grown by extra margins (the smoother's re-plans).

:class:`MarginPlanners` answers ``replan(margin, start, goal)`` for
:func:`~wmr_opt.planning.smoothing.smooth`: on the graph of a crop of the map
(:mod:`~wmr_opt.planning.cropped`), or of the whole map where a crop would hold most
of it, with the results kept per start, goal and margin.
"""

from __future__ import annotations

import logging
import math
from collections import OrderedDict
from collections.abc import Callable

import numpy as np

from wmr_opt.errors import GeometryError, NoPathError
from wmr_opt.planning.cropped import CroppedMargins, first_bound, next_bound
from wmr_opt.planning.geometry import (
    DEFAULT_DISK_SIDES,
    FreeSpace,
    GrownObstacles,
    grown_obstacles,
    with_margin,
)
from wmr_opt.planning.search import PlannedPath, Planner

logger = logging.getLogger(__name__)


#: A crop (:mod:`~wmr_opt.planning.cropped`) holding more than this fraction of the
#: obstacles saves little: the margin's graph of the whole map is built once and used.
_WHOLE_MAP_FRACTION = 0.5
#: The first bound of a crop above a margin whose length ``low`` is known: ``low``
#: plus these shares of its detour (``low`` minus the straight distance) and of the
#: margin's increase [m]. Measured on bench_smoothing's 500-obstacle map (the 7
#: margins of 100 queries, a loaded machine): 40-50 ms per query, 43-59 with 0.25
#: and 8, 51 with the first bound's excess instead (3 retries each, all at the first
#: margin); 0.02 and 1 retried 45 times.
_DETOUR_SHARE = 0.1
_MARGIN_SHARE = 4.0
#: Crop planners (and queries' lengths) kept by a :class:`MarginPlanners` (least
#: recently used dropped).
_CROP_PLANNERS = 64


class MarginPlanners:
    """Shortest polylines on the free space grown by extra margins.

    A re-plan builds the graph of the obstacles near the query only, in the ellipse
    that holds every path as short as a bound (:mod:`~wmr_opt.planning.cropped`):
    the same shortest path as the graph of the whole map, without building that for
    each new margin. A query whose crop holds most of the map uses the whole map's
    graph of the margin, built once.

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
        self._planners: dict[float, Planner | None] = {}
        self._grown: dict[float, GrownObstacles] = {}
        self._crops = CroppedMargins(free, disk_sides)
        self._crop_planners: OrderedDict[tuple, Planner | None] = OrderedDict()
        # per (start, goal) and margin: the re-plan's polyline and its length [m]
        self._found: OrderedDict[tuple, dict[float, tuple[np.ndarray | None, float]]] = \
            OrderedDict()

    def _obstacles(self, margin_m: float) -> GrownObstacles:
        """The obstacles grown by ``margin_m`` more, computed once per margin."""
        if margin_m not in self._grown:
            self._grown[margin_m] = grown_obstacles(self.free, margin_m, self.disk_sides)
        return self._grown[margin_m]

    def _planner(self, margin_m: float) -> Planner | None:
        if margin_m not in self._planners:
            grown = with_margin(self.free, margin_m, (), self.disk_sides,
                                self._obstacles(margin_m))
            self._planners[margin_m] = Planner(grown) if grown.components else None
        return self._planners[margin_m]

    def replan(self, margin_m: float, start: tuple[float, float],
               goal: tuple[float, float]) -> np.ndarray | None:
        """Shortest polyline with the extra margin, or ``None`` if there is none.

        A start or goal closer than the margin to an obstacle is handled by keeping the
        original free space around it (:func:`~wmr_opt.planning.geometry.with_margin`).
        The path is that of the whole map (see the class notes).
        """
        start = (float(start[0]), float(start[1]))
        goal = (float(goal[0]), float(goal[1]))
        known = self._found.get((start, goal), {})
        if margin_m in known:  # asked before (the warm smoothing of a query)
            self._found.move_to_end((start, goal))
            points = known[margin_m][0]
            return None if points is None else points.copy()
        bound = self._bound(margin_m, start, goal)
        while True:
            index = self._crops.select(margin_m, start, goal, bound)
            if len(index) > _WHOLE_MAP_FRACTION * self._crops.n_obstacles:
                return self._remember(margin_m, start, goal,
                                      self._whole_map_replan(margin_m, start, goal))
            found = self._cropped_replan(margin_m, index, start, goal)
            if found is None or found.length_m <= bound:
                return self._remember(margin_m, start, goal,
                                      None if found is None else found.points)
            logger.debug("margin %.4g m: the crop's path (%.4f m) is longer than its bound "
                         "%.4f m; a larger crop", margin_m, found.length_m, bound)
            bound = next_bound(start, goal, bound, found.length_m)

    def _bound(self, margin_m: float, start: tuple[float, float],
               goal: tuple[float, float]) -> float:
        """The first crop's length bound [m], from the lengths found at other margins.

        Growing the obstacles more only lengthens the shortest path, so the shortest
        length found at a larger margin is the likely bound, and the longest found at
        a smaller margin plus a share of its detour and of the margin's increase a
        good guess (:data:`_DETOUR_SHARE`, :data:`_MARGIN_SHARE`). Only a guess
        either way (the original free space kept round a start or goal near an
        obstacle grows with the margin): the crop's result is certified by its own
        length (:meth:`replan`).
        """
        growth = self.free.growth_m + margin_m
        known = [(m, length) for m, (points, length) in
                 self._found.get((start, goal), {}).items() if points is not None]
        above = [length for m, length in known if m >= margin_m]
        if above:
            return min(above) * (1.0 + 1e-12)
        below = [(length, m) for m, length in known if m < margin_m]
        if below:
            low, low_margin = max(below)
            detour = low - math.dist(start, goal)
            return low + _DETOUR_SHARE * detour + _MARGIN_SHARE * (margin_m - low_margin)
        return first_bound(start, goal, growth)

    def _remember(self, margin_m: float, start: tuple[float, float],
                  goal: tuple[float, float], points: np.ndarray | None) -> np.ndarray | None:
        """Keep the result of a re-plan (for the same call again and :meth:`_bound`)."""
        key = (start, goal)
        length = math.inf if points is None else float(
            np.sum(np.hypot(*np.diff(points, axis=0).T)))
        self._found.setdefault(key, {})[margin_m] = (
            None if points is None else points.copy(), length)
        self._found.move_to_end(key)
        if len(self._found) > _CROP_PLANNERS:
            self._found.popitem(last=False)
        return points

    def _crop_planner(self, margin_m: float, index: np.ndarray,
                      keep_points: tuple = ()) -> Planner | None:
        """The planner of a crop (``None``: no free space), kept for the next queries.

        The graph depends only on the margin, the obstacles and the kept points, so a
        query asking for the same crop again (the warm smoothing of a query, the
        margins tried for one goal) reuses it; the :data:`_CROP_PLANNERS` most recent
        are kept.
        """
        key = (margin_m, index.tobytes(), keep_points)
        if key in self._crop_planners:
            self._crop_planners.move_to_end(key)
            return self._crop_planners[key]
        grown = self._crops.free_space(margin_m, index, keep_points)
        planner = Planner(grown) if grown.components else None
        self._crop_planners[key] = planner
        if len(self._crop_planners) > _CROP_PLANNERS:
            self._crop_planners.popitem(last=False)
        return planner

    def _cropped_replan(self, margin_m: float, index: np.ndarray, start: tuple[float, float],
                        goal: tuple[float, float]) -> PlannedPath | None:
        """The shortest path on the crop of the obstacles ``index``; ``None``: none there."""
        planner = self._crop_planner(margin_m, index)
        try:
            if planner is None:
                raise GeometryError("no free space at this margin")
            return planner.query(start, goal)
        except NoPathError:
            return None
        except GeometryError:
            planner = self._crop_planner(margin_m, index, (start, goal))
            if planner is None:
                return None
            try:
                return planner.query(start, goal)
            except (NoPathError, GeometryError):
                return None

    def _whole_map_replan(self, margin_m: float, start: tuple[float, float],
                          goal: tuple[float, float]) -> np.ndarray | None:
        """:meth:`replan` on the graph of the whole map grown by ``margin_m``."""
        planner = self._planner(margin_m)
        try:
            if planner is None:
                raise GeometryError("no free space at this margin")
            return planner.query(start, goal).points
        except NoPathError:
            return None
        except GeometryError:
            grown = with_margin(self.free, margin_m, (start, goal), self.disk_sides,
                                self._obstacles(margin_m))
            if not grown.components:
                return None
            try:
                return Planner(grown).query(start, goal).points
            except (NoPathError, GeometryError):
                return None

    def replanner(self, goal: tuple[float, float]
                  ) -> Callable[[float, tuple[float, float]], np.ndarray | None]:
        """A ``replan(margin_m, start)`` callable for :func:`~wmr_opt.planning.smoothing.smooth`."""
        return lambda margin_m, start: self.replan(margin_m, start, goal)
