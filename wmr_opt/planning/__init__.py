"""Path planning: grown polygon obstacles, visibility graph, Dijkstra, verified smoothing.

The usual entry points are :func:`plan_path` (everything for one map) and
:func:`trajectory_from_map` (a map file to a timed :class:`~wmr_opt.trajectory.Trajectory`).
"""

from wmr_opt.planning.geometry import (
    FreeSpace,
    PlanningMap,
    build_free_space,
    grow_polygon,
    load_map,
    map_from_dict,
    validate_polygon,
)
from wmr_opt.planning.pipeline import PlanResult, plan_path, trajectory_from_map
from wmr_opt.planning.search import DijkstraResult, PlannedPath, Planner, dijkstra
from wmr_opt.planning.smoothing import PathCheck, SmoothedPath, check_path, smooth
from wmr_opt.planning.timing import sample_trajectory, timed_trajectory
from wmr_opt.planning.visibility import VisibilityGraph

__all__ = [
    "DijkstraResult",
    "FreeSpace",
    "PathCheck",
    "PlanResult",
    "PlannedPath",
    "Planner",
    "PlanningMap",
    "SmoothedPath",
    "VisibilityGraph",
    "build_free_space",
    "check_path",
    "dijkstra",
    "grow_polygon",
    "load_map",
    "map_from_dict",
    "plan_path",
    "sample_trajectory",
    "smooth",
    "timed_trajectory",
    "trajectory_from_map",
    "validate_polygon",
]
