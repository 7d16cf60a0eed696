"""A path of zero length: the robot is asked to go where it already stands."""

from __future__ import annotations

import math

import numpy as np

from wmr_opt.planning.geometry import FreeSpace
from wmr_opt.planning.smoothing.methods import Method
from wmr_opt.planning.smoothing.smooth import SmoothedPath
from wmr_opt.planning.smoothing.verify import PathCheck
from wmr_opt.trajectory import ArcLengthPath, PathTrajectory, SpeedProfile


class HoldPath(ArcLengthPath):
    """A path of length 0 at one point, with a tangent direction (the held heading).

    Parameters
    ----------
    point_m : tuple of float
        The point [m].
    heading_rad : float
        The tangent direction reported at the point [rad].
    """

    def __init__(self, point_m: tuple[float, float], heading_rad: float = 0.0) -> None:
        self.length_m = 0.0
        self.point_m = np.asarray(point_m, dtype=float).reshape(2)
        self.tangent = np.array([math.cos(heading_rad), math.sin(heading_rad)])

    def evaluate(self, s_m: np.ndarray) -> np.ndarray:
        """Position, unit tangent and zero higher derivatives, shape ``(5, *s.shape, 2)``."""
        s = np.asarray(s_m, dtype=float)
        out = np.zeros((5, *s.shape, 2))
        out[0] = self.point_m
        out[1] = self.tangent
        return out


class RestProfile(SpeedProfile):
    """A speed profile of length 0 at rest: arc length 0 and all derivatives 0.

    Parameters
    ----------
    speed_mps : float
        Nominal speed [m/s] (never reached).
    """

    def __init__(self, speed_mps: float = 0.1) -> None:
        super().__init__(0.0, speed_mps, 0.0)

    def evaluate(self, t_s: np.ndarray) -> np.ndarray:
        """Zeros of shape ``(5, *t.shape)``: at rest at arc length 0."""
        return np.zeros((5, *np.shape(t_s)))


def hold_trajectory(smoothed: SmoothedPath, speed_mps: float = 0.1) -> PathTrajectory:
    """The trajectory of duration 0 that holds a :func:`hold_path`'s pose.

    Parameters
    ----------
    smoothed : SmoothedPath
        A ``"hold"`` path.
    speed_mps : float
        Nominal speed [m/s] (never reached).

    Returns
    -------
    PathTrajectory
        At rest at the point, heading the held heading, for all times.
    """
    return PathTrajectory(smoothed.path, RestProfile(speed_mps))


def hold_path(point_m: tuple[float, float], heading_rad: float | None,
              free: FreeSpace) -> SmoothedPath:
    """The smoothed "path" of a query whose start equals its goal.

    Parameters
    ----------
    point_m : tuple of float
        Start and goal [m].
    heading_rad : float or None
        Heading to hold [rad] (0 if not given).
    free : FreeSpace
        The free space (for the clearance of the point).

    Returns
    -------
    SmoothedPath
        Method ``"hold"``: length 0, curvature 0, collision-free (the start was checked
        to be free), clearance the point's distance to the free space's boundary.
    """
    path = HoldPath(point_m, 0.0 if heading_rad is None else heading_rad)
    clearance = float(free.distance_to_boundary(np.array([point_m]))[0])
    check = PathCheck(True, clearance, 0.0, 0.0, 0.0, 0.0)
    return SmoothedPath(path, Method.HOLD, check, 0.0, np.array([point_m, point_m], dtype=float))
