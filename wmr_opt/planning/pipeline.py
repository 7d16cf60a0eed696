"""The whole planner on one map: grow, build the graph, search, smooth, time.

:func:`plan_map` returns every intermediate result (for the CLI and figures);
:func:`trajectory_from_map` is the simulator's entry point.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wmr_opt.errors import ConfigError, GeometryError, NoPathError
from wmr_opt.planning.cropped import CroppedMargins, first_bound, next_bound
from wmr_opt.planning.geometry import (
    DEFAULT_DISK_SIDES,
    FreeSpace,
    GrownObstacles,
    PlanningMap,
    free_space_of,
    grown_obstacles,
    load_map,
    with_margin,
)
from wmr_opt.planning.search import PlannedPath, Planner
from wmr_opt.planning.smoothing import SmoothedPath, smooth
from wmr_opt.planning.smoothing.hold import hold_path, hold_trajectory
from wmr_opt.planning.smoothing.stop_and_turn import StopAndTurnTrajectory
from wmr_opt.planning.timing import timed_trajectory
from wmr_opt.trajectory import ArcLengthPath, PathTrajectory

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class PlanResult:
    """Everything the planner computed for one map.

    Attributes
    ----------
    map : PlanningMap
        The validated map.
    free : FreeSpace
        Grown obstacles and free space.
    planner : Planner
        The planner (with its visibility graph).
    shortest : PlannedPath
        The shortest polyline.
    smoothed : SmoothedPath
        The verified smooth path.
    trajectory : PathTrajectory
        The timed reference.
    """

    map: PlanningMap
    free: FreeSpace
    planner: Planner
    shortest: PlannedPath
    smoothed: SmoothedPath
    trajectory: PathTrajectory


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


def margin_replanner(free: FreeSpace, start: tuple[float, float], goal: tuple[float, float],
                     disk_sides: int = DEFAULT_DISK_SIDES
                     ) -> Callable[[float, tuple[float, float]], np.ndarray | None]:
    """A ``replan(margin_m, start)`` callable for one query (see :class:`MarginPlanners`)."""
    del start  # the start is passed to each call (it moves with a lead-in arc)
    return MarginPlanners(free, disk_sides).replanner(goal)


def plan_path(planning_map: PlanningMap, disk_sides: int = DEFAULT_DISK_SIDES) -> PlanResult:
    """Plan, smooth and time the path of a map.

    Raises
    ------
    GeometryError
        On invalid polygons or a start/goal inside an obstacle.
    NoPathError
        If the goal cannot be reached.
    """
    free = free_space_of(planning_map, disk_sides)
    if not free.components:
        raise NoPathError("map: the grown obstacles and walls leave no free space")
    planner = Planner(free)
    shortest = planner.query(planning_map.start, planning_map.goal)
    if shortest.length_m == 0.0:  # already there: a trajectory of length 0 holds the pose
        smoothed = hold_path(planning_map.start, planning_map.start_heading_rad, free)
        trajectory = hold_trajectory(smoothed, planning_map.speed_mps)
        return PlanResult(planning_map, free, planner, shortest, smoothed, trajectory)
    t0 = time.perf_counter()
    smoothed = smooth(shortest.points, free,
                      margin_replanner(free, planning_map.start, planning_map.goal, disk_sides),
                      planning_map.start_heading_rad, planning_map.max_curvature_per_m,
                      max_curvature_rate_per_m2=planning_map.max_curvature_rate_per_m2)
    logger.info("smoothing (%s) took %.3f s", smoothed.method, time.perf_counter() - t0)
    trajectory = reference_of(smoothed, planning_map, planning_map.speed_mps,
                              planning_map.max_accel_mps2)
    return PlanResult(planning_map, free, planner, shortest, smoothed, trajectory)


def with_start_pose(planning_map: PlanningMap,
                    start_pose: tuple[float, float, float]) -> PlanningMap:
    """The map with its start point and start heading replaced by a robot's pose.

    Parameters
    ----------
    planning_map : PlanningMap
        The map.
    start_pose : tuple of float
        ``(x_m, y_m, phi_rad)``: the robot's initial position [m] and heading [rad].

    Returns
    -------
    PlanningMap
        The same map starting at ``(x_m, y_m)`` heading ``phi_rad``.
    """
    x, y, phi = (float(v) for v in start_pose)
    if not all(math.isfinite(v) for v in (x, y, phi)):
        raise ConfigError(f"initial: expected a finite start pose, got {start_pose}")
    return dataclasses.replace(planning_map, start=(x, y), start_heading_rad=phi)


def cruise_speed_within_bounds(smoothed: SmoothedPath, planning_map: PlanningMap,
                               speed_mps: float) -> float:
    """The cruise speed [m/s], lowered where the smoothed path exceeds the map's bounds.

    A path over the curvature bound ``kappa_max`` is followed at
    ``speed * kappa_bound / kappa_max``, and one over the curvature-rate bound at
    ``speed * sqrt(rate_bound / rate_max)``, so its yaw rate ``v kappa`` and yaw
    acceleration ``v^2 dkappa/ds`` (and with them the wheel speeds and torques they take)
    stay within what a path inside the bounds asks at the map's speed.
    """
    check = smoothed.check
    factor = 1.0
    if check.max_curvature_per_m > planning_map.max_curvature_per_m > 0:
        factor = min(factor, planning_map.max_curvature_per_m / check.max_curvature_per_m)
    rate_bound = planning_map.max_curvature_rate_per_m2
    if math.isfinite(rate_bound) and check.max_curvature_rate_per_m2 > rate_bound > 0:
        factor = min(factor, math.sqrt(rate_bound / check.max_curvature_rate_per_m2))
    if factor < 1.0:
        logger.warning("the smoothed path exceeds the map's curvature bounds: cruise speed "
                       "lowered from %.4g to %.4g m/s", speed_mps, speed_mps * factor)
    return speed_mps * factor


def reference_of(smoothed: SmoothedPath, planning_map: PlanningMap, speed_mps: float,
                 max_accel_mps2: float) -> PathTrajectory:
    """The cruise-timed reference of a smoothed path.

    A ``"polyline"`` fallback with corners (or a start heading to turn to) is driven
    leg by leg from rest to rest with turns on the spot at a peak yaw rate of
    ``speed_mps * max_curvature_per_m``
    (:class:`~wmr_opt.planning.smoothing.stop_and_turn.StopAndTurnTrajectory`); any
    other path is followed at the cruise speed with ramps, lowered where the path exceeds
    the map's curvature bounds (:func:`cruise_speed_within_bounds`).
    """
    if smoothed.method == "polyline" and (len(smoothed.polyline) > 2
                                          or planning_map.start_heading_rad is not None):
        return StopAndTurnTrajectory(smoothed.polyline, smoothed.path, speed_mps,
                                     max_accel_mps2,
                                     speed_mps * planning_map.max_curvature_per_m,
                                     planning_map.start_heading_rad)
    return timed_trajectory(smoothed.path,
                            cruise_speed_within_bounds(smoothed, planning_map, speed_mps),
                            max_accel_mps2)


def trajectory_from_map(path: str | Path, speed_mps: float | None = None,
                        max_accel_mps2: float | None = None,
                        start_pose: tuple[float, float, float] | None = None,
                        timing: Callable[[ArcLengthPath], PathTrajectory] | None = None
                        ) -> PathTrajectory:
    """Load a map file, plan the shortest path, smooth it and time it.

    Parameters
    ----------
    path : str or Path
        Map file (TOML or JSON; see ``wmr-opt plan --help``).
    speed_mps : float, optional
        Cruise speed [m/s]; the map's ``speed_mps`` by default.
    max_accel_mps2 : float, optional
        Peak ramp acceleration [m/s^2]; the map's ``max_accel_mps2`` by default.
    start_pose : tuple of float, optional
        ``(x_m, y_m, phi_rad)``: plan from this pose (the robot's initial position [m] and
        heading [rad]) instead of the map's ``start`` and ``start_heading_deg``.
    timing : callable, optional
        Times the smoothed path (e.g. the time-optimal profile of
        :func:`wmr_opt.planning.timing.time_path`); replaces the cruise timing.

    Returns
    -------
    PathTrajectory
        The timed reference (x_r, y_r, phi_r and derivatives to third order).
    """
    planning_map = load_map(path)
    if start_pose is not None:
        planning_map = with_start_pose(planning_map, start_pose)
    try:
        result = plan_path(planning_map)
    except GeometryError as err:
        if start_pose is None:
            raise
        raise GeometryError(f"initial: the start pose {tuple(start_pose)} on map {path}: "
                            f"{err}") from err
    if result.smoothed.method == "hold":
        return result.trajectory
    if timing is not None and result.smoothed.method != "polyline":
        return timing(result.smoothed.path)
    if speed_mps is None and max_accel_mps2 is None:
        return result.trajectory
    return reference_of(result.smoothed, result.map,
                        result.map.speed_mps if speed_mps is None else speed_mps,
                        result.map.max_accel_mps2 if max_accel_mps2 is None
                        else max_accel_mps2)
