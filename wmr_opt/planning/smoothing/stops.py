"""Stops only where they are needed: smooth legs between the corners that cannot be rounded.

When no curvature-continuous path within the bounds exists for the whole polyline (a
channel a few centimetres wide leaves no room for a turn of radius ``1 / kappa_max``),
a differential-drive robot can still follow it: it comes to rest at a corner, turns on
the spot and drives on. :func:`split_at_stops` finds the corners that need it: from
the start (or the last stop) the longest leg whose smoothing is within every bound
(collision-free, curvature, ``|d kappa / ds|`` and length) is taken, the leg to the goal
first, then each shorter by one corner; the robot stops where it ends. A leg of one
polyline segment is the segment itself (always within the bounds), so the split
always exists; with every corner a stop it is
the polyline driven with stops (:mod:`.stop_and_turn`). A start heading the first leg
cannot honour is a turn on the spot at the start.

The legs are joined by :class:`~wmr_opt.trajectory.JoinedPath`; the stops are
:class:`~wmr_opt.trajectory.PathStop` (where, and the turn from the arriving leg's
tangent to the leaving one's), timed by :class:`~wmr_opt.trajectory.StopsTrajectory`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from wmr_opt.planning.smoothing.constants import TUNING
from wmr_opt.planning.smoothing.verify import PathCheck
from wmr_opt.trajectory import ArcLengthPath, JoinedPath, PathStop, wrap_angle

logger = logging.getLogger(__name__)


#: ``leg(points, start_heading_rad)``: the leg through ``points`` (``(k, 2)`` [m]) and
#: its check when within every bound, else ``None``.
LegSmoother = Callable[[np.ndarray, float | None], tuple[ArcLengthPath, PathCheck] | None]


@dataclass(frozen=True)
class StopsSplit:
    """The polyline split into smooth legs at the corners where the robot stops.

    Attributes
    ----------
    path : JoinedPath
        The legs end to end.
    check : PathCheck
        The legs' checks combined (all collision-free, the smallest clearance, the
        largest curvature, rate and jump, the total length).
    stops : tuple of PathStop
        The stops, in order along the path.
    corners : tuple of int
        Polyline indices of the stop corners (0: a turn at the start).
    """

    path: JoinedPath
    check: PathCheck
    stops: tuple[PathStop, ...]
    corners: tuple[int, ...]


def combined_check(checks: list[PathCheck]) -> PathCheck:
    """One check for legs driven one after the other (their stops are not checked)."""
    return PathCheck(all(c.collision_free for c in checks),
                     min(c.min_clearance_m for c in checks),
                     max(c.max_curvature_per_m for c in checks),
                     float(sum(c.length_m for c in checks)),
                     max(c.max_curvature_rate_per_m2 for c in checks),
                     max(c.max_curvature_jump_per_m for c in checks))


def split_at_stops(pts: np.ndarray, start_heading_rad: float | None, leg: LegSmoother,
                   straight: Callable[[np.ndarray], tuple[ArcLengthPath, PathCheck]],
                   whole_failed: bool = True, max_trials: int | None = None) -> StopsSplit:
    """Split ``pts`` into legs within the bounds, stopping at the fewest corners found.

    Parameters
    ----------
    pts : numpy.ndarray
        ``(k, 2)`` cleaned polyline [m], ``k >= 2``.
    start_heading_rad : float, optional
        Heading at the start [rad]; a turn on the spot at the start when the first leg
        cannot honour it.
    leg : callable
        ``leg(points, heading)``: the smoothed leg and its check if within every bound,
        else ``None`` (see :data:`LegSmoother`).
    straight : callable
        ``straight(points)``: a single segment as a path and its check.
    whole_failed : bool
        The whole polyline (with the start heading) is known to have no leg within the
        bounds: it is not tried again.
    max_trials : int, optional
        Most legs smoothed in all (``TUNING.trials_per_corner`` per corner by default);
        once spent, the remaining corners are stops (single segments, always within
        the bounds).

    Returns
    -------
    StopsSplit
    """
    n = len(pts)
    legs: list[tuple[ArcLengthPath, PathCheck]] = []
    ends: list[int] = []
    heading = start_heading_rad
    start_turn = False
    trials = max_trials if max_trials is not None else TUNING.trials_per_corner * max(n - 2, 1)
    i = 0
    if heading is not None and whole_failed and n > 2:
        # the heading costs the whole path its bounds: a turn on the spot at the start
        # and the whole polyline as one leg, if that is within them, is one stop
        trials -= 1
        got = leg(pts, None)
        if got is not None:
            legs.append(got)
            ends.append(n - 1)
            i, heading, start_turn = n - 1, None, True
    while i < n - 1:
        found: tuple[int, tuple[ArcLengthPath, PathCheck]] | None = None
        # the longest leg first: a stop ends a leg only where no longer one fits
        for j in range(n - 1, i if heading is not None else i + 1, -1):
            if whole_failed and i == 0 and j == n - 1 and heading == start_heading_rad:
                continue
            if trials <= 0:
                break
            trials -= 1
            got = leg(pts[i:j + 1], heading)
            if got is not None:
                found = (j, got)
                break
        if found is None and heading is not None:
            heading, start_turn = None, True  # a turn on the spot at the start first
            continue
        j, got = found if found is not None else (i + 1, straight(pts[i:i + 2]))
        legs.append(got)
        ends.append(j)
        i, heading = j, None
    path = JoinedPath([p for p, _ in legs])
    starts, finishes = path.tangent_angles()
    stops: list[PathStop] = []
    corners: list[int] = []
    if start_turn and start_heading_rad is not None:
        turn = float(wrap_angle(starts[0] - start_heading_rad))
        if abs(turn) > TUNING.min_turn_rad:
            stops.append(PathStop(0.0, (float(pts[0][0]), float(pts[0][1])),
                                  float(start_heading_rad), turn))
            corners.append(0)
    for j in range(1, len(legs)):
        turn = float(wrap_angle(starts[j] - finishes[j - 1]))
        corner = ends[j - 1]
        if abs(turn) > TUNING.min_turn_rad:
            stops.append(PathStop(float(path.offsets_m[j]),
                                  (float(pts[corner][0]), float(pts[corner][1])),
                                  float(finishes[j - 1]), turn))
            corners.append(corner)
    logger.info("smoothing: %d leg(s), stops and turns on the spot at %d corner(s) of %d",
                len(legs), len(corners), n - 2)
    return StopsSplit(path, combined_check([c for _, c in legs]), tuple(stops),
                      tuple(corners))
