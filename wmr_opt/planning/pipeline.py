"""The whole planner on one map: grow, build the graph, search, smooth, time.

:func:`plan_path` returns every intermediate result (for the CLI and figures);
:func:`plan_reference` adds the timing rule (cruise or optimal) shared by ``wmr-opt plan``,
the pipeline's plan stage and a scenario's ``plan`` reference
(:func:`trajectory_from_map`).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wmr_opt.errors import ConfigError, GeometryError, NoPathError
from wmr_opt.model.params import RobotParams, UncertaintyBox
from wmr_opt.planning.geometry import (
    DEFAULT_DISK_SIDES,
    FreeSpace,
    PlanningMap,
    free_space_of,
    load_map,
)
from wmr_opt.planning.margins import MarginPlanners
from wmr_opt.planning.search import PlannedPath, Planner
from wmr_opt.planning.smoothing import SmoothedPath, smooth
from wmr_opt.planning.smoothing.hold import hold_path, hold_trajectory
from wmr_opt.planning.smoothing.stop_and_turn import StopAndTurnTrajectory
from wmr_opt.planning.timing import (
    PlanTiming,
    SlowPiece,
    TimingReport,
    bounded_cruise_trajectory,
    slow_pieces,
    time_path,
    timed_trajectory,
    timing_plants,
)
from wmr_opt.trajectory import JoinedPath, PathStop, PathTrajectory, StopsTrajectory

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


def margin_replanner(free: FreeSpace, goal: tuple[float, float],
                     disk_sides: int = DEFAULT_DISK_SIDES
                     ) -> Callable[[float, tuple[float, float]], np.ndarray | None]:
    """A ``replan(margin_m, start)`` callable for one query to ``goal`` [m].

    The start is an argument of each call (it moves with a lead-in arc); see
    :class:`MarginPlanners`.
    """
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
                      margin_replanner(free, planning_map.goal, disk_sides),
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


def exceeds_bounds(smoothed: SmoothedPath, planning_map: PlanningMap) -> bool:
    """Whether the smoothed path's check exceeds the map's curvature or curvature-rate bound."""
    check = smoothed.check
    rate_bound = planning_map.max_curvature_rate_per_m2
    return (check.max_curvature_per_m > planning_map.max_curvature_per_m > 0
            or (math.isfinite(rate_bound)
                and check.max_curvature_rate_per_m2 > rate_bound > 0))


def plan_slow_pieces(result: PlanResult) -> list[SlowPiece]:
    """Where the cruise-timed reference drives below the cruise speed for the bounds.

    A path sharper than the map's curvature bounds is slowed there only
    (:func:`~wmr_opt.planning.timing.bounded_cruise_trajectory`); empty for a path within
    them and for the paths driven with stops (:data:`CRUISE_ONLY_METHODS`).
    """
    smoothed, planning_map = result.smoothed, result.map
    if not optimal_timing_applies(smoothed) or not exceeds_bounds(smoothed, planning_map):
        return []
    return slow_pieces(smoothed.path, planning_map.speed_mps, planning_map.max_accel_mps2,
                       planning_map.max_curvature_per_m,
                       planning_map.max_curvature_rate_per_m2)


def turn_limits(planning_map: PlanningMap, speed_mps: float) -> tuple[float, float]:
    """Peak yaw rate [rad/s] and yaw acceleration [rad/s^2] of a turn on the spot.

    What a path within the map's bounds asks at ``speed_mps``: ``v kappa_max`` and
    ``v^2 (dkappa/ds)_max``, so the wheels turn on the spot within what they do on the
    tightest piece of a smooth path.
    """
    rate = planning_map.max_curvature_rate_per_m2
    return (speed_mps * planning_map.max_curvature_per_m,
            speed_mps**2 * rate if math.isfinite(rate) and rate > 0 else math.inf)


def plan_stops(result: PlanResult) -> list[PathStop]:
    """Where the planned reference stops and turns on the spot (empty when it does not).

    A ``"stops"`` path's stops; a ``"polyline"`` path driven with stops turns at every
    corner (and at the start, to leave along the first leg from a start heading).
    """
    trajectory = result.trajectory
    if isinstance(trajectory, StopsTrajectory):
        return list(trajectory.stops)
    if isinstance(trajectory, StopAndTurnTrajectory):
        offsets = trajectory.profile.leg_offsets_m
        return [PathStop(float(offsets[j]), (float(trajectory.points[j][0]),
                                          float(trajectory.points[j][1])),
                         float(trajectory.turn_from[j]), float(trajectory.turn_by[j]))
                for j in range(len(trajectory.turn_by)) if trajectory.turn_by[j] != 0.0]
    return []


#: Smoothing methods whose reference keeps its own timing under ``--timing optimal``: a
#: pose held in place, and the paths driven from rest to rest with turns on the spot
#: (the time-optimal profile of one arc-length path cannot stop and turn at a corner).
CRUISE_ONLY_METHODS = ("hold", "polyline", "stops")


def optimal_timing_applies(smoothed: SmoothedPath) -> bool:
    """Whether ``--timing optimal`` (``[timing] method = "optimal"``) retimes this path.

    Not for the :data:`CRUISE_ONLY_METHODS`, whose stops the time-optimal profile of one
    arc-length path does not know; the CLI and the pipeline both ask this.
    """
    return smoothed.method not in CRUISE_ONLY_METHODS


def reference_of(smoothed: SmoothedPath, planning_map: PlanningMap, speed_mps: float,
                 max_accel_mps2: float) -> PathTrajectory:
    """The cruise-timed reference of a smoothed path.

    A ``"stops"`` path is driven leg by leg from rest to rest with turns on the spot at
    its stops within :func:`turn_limits`
    (:class:`~wmr_opt.trajectory.StopsTrajectory`). A ``"polyline"`` fallback with
    corners (or a start heading to turn to) is driven
    leg by leg from rest to rest with turns on the spot at a peak yaw rate of
    ``speed_mps * max_curvature_per_m``
    (:class:`~wmr_opt.planning.smoothing.stop_and_turn.StopAndTurnTrajectory`); any
    other path is followed at the cruise speed with ramps; where it is sharper than the
    map's curvature bounds the speed is lowered there only, to
    ``speed * kappa_max / |kappa|`` and ``speed * sqrt(rate_max / |dkappa/ds|)``, with
    ramps of ``max_accel_mps2`` into and out of the slow pieces
    (:func:`~wmr_opt.planning.timing.bounded_cruise_trajectory`).
    """
    if smoothed.method == "stops":
        assert isinstance(smoothed.path, JoinedPath)
        return StopsTrajectory(smoothed.path, smoothed.stops, speed_mps, max_accel_mps2,
                               *turn_limits(planning_map, speed_mps))
    if smoothed.method == "polyline" and (len(smoothed.polyline) > 2
                                          or planning_map.start_heading_rad is not None):
        return StopAndTurnTrajectory(smoothed.polyline, smoothed.path, speed_mps,
                                     max_accel_mps2,
                                     speed_mps * planning_map.max_curvature_per_m,
                                     planning_map.start_heading_rad)
    if not exceeds_bounds(smoothed, planning_map):
        return timed_trajectory(smoothed.path, speed_mps, max_accel_mps2)
    return bounded_cruise_trajectory(smoothed.path, speed_mps, max_accel_mps2,
                                     planning_map.max_curvature_per_m,
                                     planning_map.max_curvature_rate_per_m2)[0]


def plan_reference(planning_map: PlanningMap, timing: PlanTiming | None = None,
                   robot: RobotParams | None = None, box: UncertaintyBox | None = None, *,
                   speed_mps: float | None = None, max_accel_mps2: float | None = None
                   ) -> tuple[PlanResult, TimingReport]:
    """The planned reference of a map: plan, smooth, then cruise or optimal timing.

    The one rule of ``wmr-opt plan``, the pipeline's plan stage and a scenario's ``plan``
    reference: the path is timed in minimum time (``timing.method == "optimal"``) when
    :func:`optimal_timing_applies`, else it keeps the cruise timing of
    :func:`reference_of` (a pose held in place keeps its own).

    Parameters
    ----------
    planning_map : PlanningMap
        The map (its start pose already replaced where the robot starts elsewhere).
    timing : PlanTiming, optional
        Method, grid, ``nominal`` and limits (default: the map's ``[timing]``, else
        cruise).
    robot, box : RobotParams, UncertaintyBox, optional
        The nominal robot and the uncertainty box whose plants an optimal timing bounds
        (:func:`~wmr_opt.planning.timing.timing_plants`; the defaults when not given).
    speed_mps, max_accel_mps2 : float, optional
        Cruise speed [m/s] and ramp acceleration [m/s^2] of the cruise timing (default:
        the map's).

    Returns
    -------
    tuple
        The plan (its ``trajectory`` the reference) and the report of the timing applied
        (``method`` ``"cruise"`` where the optimal timing does not apply).
    """
    timing = timing if timing is not None else (planning_map.timing or PlanTiming())
    result = plan_path(planning_map)
    if timing.method == "optimal" and optimal_timing_applies(result.smoothed):
        plants = timing_plants(robot, box, timing.nominal)
        traj, report = time_path(result.smoothed.path, "optimal", limits=timing.limits,
                                 plants=plants, grid_points=timing.grid_points)
        return dataclasses.replace(result, trajectory=traj), report
    if result.smoothed.method != "hold" and (speed_mps is not None
                                             or max_accel_mps2 is not None):
        traj = reference_of(result.smoothed, result.map,
                            result.map.speed_mps if speed_mps is None else speed_mps,
                            result.map.max_accel_mps2 if max_accel_mps2 is None
                            else max_accel_mps2)
        result = dataclasses.replace(result, trajectory=traj)
    return result, TimingReport("cruise", result.trajectory.duration_s)


def trajectory_from_map(path: str | Path, speed_mps: float | None = None,
                        max_accel_mps2: float | None = None,
                        start_pose: tuple[float, float, float] | None = None,
                        timing: PlanTiming | None = None, robot: RobotParams | None = None,
                        box: UncertaintyBox | None = None) -> PathTrajectory:
    """Load a map file and return its planned reference (:func:`plan_reference`).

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
    timing : PlanTiming, optional
        The timing (default: cruise, whatever the map's ``[timing]`` says).
    robot, box : RobotParams, UncertaintyBox, optional
        The plants an optimal timing bounds.

    Returns
    -------
    PathTrajectory
        The timed reference (x_r, y_r, phi_r and derivatives to third order).
    """
    planning_map = load_map(path)
    if start_pose is not None:
        planning_map = with_start_pose(planning_map, start_pose)
    try:
        result, _report = plan_reference(planning_map, timing or PlanTiming(), robot, box,
                                         speed_mps=speed_mps, max_accel_mps2=max_accel_mps2)
    except GeometryError as err:
        if start_pose is None:
            raise
        raise GeometryError(f"initial: the start pose {tuple(start_pose)} on map {path}: "
                            f"{err}") from err
    return result.trajectory
