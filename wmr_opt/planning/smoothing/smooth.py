"""The smoothing driver: cubic spline first, then the repairs; the shortest verified wins.

The paper's cubic spline (:func:`~wmr_opt.planning.smoothing.cubic_spline`) is tried
first and verified. When it leaves the free space or bends more than the bound, the
local tangent-circle repair runs with radii slightly above ``1 / max_curvature``
(:func:`~wmr_opt.planning.smoothing.tangent_circle_path`; with a start heading, when
no radius passes, again with the corners re-planned from the end of the lead-in turn,
:func:`~wmr_opt.planning.smoothing.tangent_circles.replanned_lead_in_path`); if that
is not close enough to the polyline's length, the polyline is re-planned with
obstacles grown by small extra margins and filleted within them
(:func:`~wmr_opt.planning.smoothing.fillet_path`), an optional start heading being
honoured by a lead-in arc the re-plan starts from (:func:`_aim_lead_in`).

The order is one table, :data:`CHOOSER`: typed steps (:class:`~.methods.Strategy`,
each of one :class:`~.methods.Method`) run in turn on the query until one gives the
result; the last (the polyline) always does.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString
from threadpoolctl import threadpool_limits

from wmr_opt.errors import GeometryError
from wmr_opt.planning.geometry import FreeSpace
from wmr_opt.planning.smoothing.budget import WorkBudget
from wmr_opt.planning.smoothing.constants import TUNING
from wmr_opt.planning.smoothing.fillet import (
    fillet_path,
    lead_in_arc,
    merges_chains,
)
from wmr_opt.planning.smoothing.methods import Method, Strategy
from wmr_opt.planning.smoothing.pieces import (
    Piece,
    pieces_path,
)
from wmr_opt.planning.smoothing.spline import clean_polyline, cubic_spline
from wmr_opt.planning.smoothing.stops import split_at_stops
from wmr_opt.planning.smoothing.tangent_circles import (
    replanned_lead_in_path,
    tangent_circle_path,
)
from wmr_opt.planning.smoothing.verify import (
    PathCheck,
    check_path,
    exceeds_curvature,
    leaves_free_space,
)
from wmr_opt.trajectory import ArcLengthPath, JoinedPath, PathStop, wrap_angle

logger = logging.getLogger(__name__)

#: The public name of ``TUNING.max_length_ratio``.
MAX_LENGTH_RATIO = TUNING.max_length_ratio

#: ``replan(margin_m, start)``: shortest polyline with obstacles grown by the margin.
Replan = Callable[[float, tuple[float, float]], np.ndarray | None]


@dataclass(frozen=True)
class SmoothedPath:
    """A smoothed path and how it was obtained.

    Attributes
    ----------
    path : ArcLengthPath or JoinedPath
        The smooth path, parameterised by arc length (with stops: its smooth legs).
    method : Method
        A :class:`~.methods.Method` (equal to its string): ``"cubic"`` (the paper's
        spline passed verification), ``"circles"`` (repaired locally by
        :func:`~wmr_opt.planning.smoothing.tangent_circle_path`), ``"fillet"``
        (repaired by re-planning with a margin), ``"stops"`` (smooth legs and turns on
        the spot at the corners no leg within the bounds rounds, :mod:`.stops`),
        ``"polyline"`` (:func:`polyline_fallback`) or ``"hold"``.
    check : PathCheck
        Its verification.
    margin_m : float
        Extra margin of the re-planned polyline (0 for ``"cubic"``) [m].
    polyline : numpy.ndarray
        The polyline that was smoothed, ``(k, 2)`` [m].
    stops : tuple of PathStop
        Where the robot stops and turns on the spot (method ``"stops"``; empty
        otherwise).
    """

    path: ArcLengthPath | JoinedPath
    method: Method
    check: PathCheck
    margin_m: float
    polyline: np.ndarray
    stops: tuple[PathStop, ...] = ()


def _aim_lead_in(poly: np.ndarray, heading: float, radius: float,
                 replan_from: Callable[[tuple[float, float]], np.ndarray | None],
                 reverse_turn: bool = False, iterations: int = 4,
                 rate: float = math.inf) -> np.ndarray:
    """Re-plan from the end of the lead-in arc until the arc aims at the first corner.

    The lead-in arc leaves the start along ``heading`` and ends where its tangent
    points at the polyline's first corner; the rest of the path is re-planned from
    that point, which may change the first corner, so the two are iterated.
    """
    for _ in range(iterations):
        lead = lead_in_arc(poly[0], heading, poly[1], radius, reverse_turn, rate)
        if lead is None or not lead[0]:
            return poly
        rest = replan_from((float(lead[1][0]), float(lead[1][1])))
        if rest is None or len(rest) < 2:
            return poly
        new = np.vstack([poly[0], rest[1:]])
        if len(new) == len(poly) and np.array_equal(new[1], poly[1]):
            return new
        poly = new
    return poly


def _default_margins(pts: np.ndarray, min_radius_m: float) -> tuple[float, ...]:
    """Re-plan margins to try [m], derived from the polyline's sharpest corner.

    The first is the deviation of a fillet of ``min_radius_m`` at the sharpest turn
    (capped at 120 degrees), over ``TUNING.deviation_use``,
    rounded up to 1e-4 m times a power of two (so graphs per margin can be reused across
    queries); then larger and smaller multiples of it.
    """
    seg = np.diff(pts, axis=0)
    ang = np.abs(np.diff(np.unwrap(np.arctan2(seg[:, 1], seg[:, 0])))) if len(seg) > 1 \
        else np.zeros(1)
    th = float(min(np.max(ang, initial=0.0), math.radians(120)))
    base = max(min_radius_m * (1.0 / math.cos(th / 2) - 1.0) / TUNING.deviation_use, 1e-4)
    base = 1e-4 * 2.0 ** math.ceil(math.log2(base / 1e-4))
    return (base, 2 * base, 4 * base, base / 4, base / 16, 8 * base, 16 * base)


def _fingerprint(path: ArcLengthPath, stations: int = 257) -> bytes:
    """The path's length and points at evenly spaced stations, as bytes (equal paths)."""
    s = np.linspace(0.0, path.length_m, stations)
    return np.float64(path.length_m).tobytes() + path.evaluate(s)[0].tobytes()


class _Candidates:
    """The collision-free candidates of one :func:`smooth` call, ranked by the bounds.

    Parameters
    ----------
    free : FreeSpace
        The free space the candidates are verified against.
    max_curvature_per_m : float
        Curvature bound [1/m].
    max_length_m : float
        Length bound [m].
    max_curvature_rate_per_m2 : float
        Bound on ``|d kappa / ds|`` [1/m^2].
    work : WorkBudget, optional
        The query's work left (unbounded by default); each verification is charged.
    """

    def __init__(self, free: FreeSpace, max_curvature_per_m: float,
                 max_length_m: float, max_curvature_rate_per_m2: float = math.inf,
                 work: WorkBudget | None = None) -> None:
        self.free = free
        self.work = work if work is not None else WorkBudget(math.inf)
        self.max_curvature_per_m = max_curvature_per_m
        self.max_length_m = max_length_m
        self.max_curvature_rate_per_m2 = max_curvature_rate_per_m2
        self.found: list[SmoothedPath] = []
        self._seen: set[tuple[str, float, bytes]] = set()

    def score(self, c: SmoothedPath) -> tuple[bool, bool, bool, float]:
        """Sort key: all bounds met, then the curvature bound, then the rate bound, then length."""
        k_ok = c.check.max_curvature_per_m <= self.max_curvature_per_m
        r_ok = c.check.max_curvature_rate_per_m2 <= self.max_curvature_rate_per_m2
        l_ok = c.check.length_m <= self.max_length_m
        return (not (k_ok and l_ok and r_ok), not k_ok, not r_ok, c.check.length_m)

    def consider(self, path: ArcLengthPath, method: Method, margin: float,
                 poly: np.ndarray, rate_bound: bool = True) -> SmoothedPath | None:
        """Verify a path and keep it if collision-free; returned if also within the bounds.

        With ``rate_bound=False`` (the paper's cubic spline, accepted as before) the
        ``|d kappa / ds|`` bound does not decide whether it is returned. A path equal to
        one considered before (e.g. a fillet whose corner chains needed no merging) is
        not verified again: it was not returned then, so ``None``; nor is one no shorter
        than a candidate within all bounds (it cannot be the best).
        """
        if any(not self.score(c)[0] and c.check.length_m <= path.length_m
               for c in self.found):
            return None
        key = (method, margin, _fingerprint(path))
        if key in self._seen:
            return None
        self._seen.add(key)
        self.work.spend(TUNING.verify_evaluations_per_m * path.length_m)
        # a path leaving the free space is rejected: its curvature is not measured
        cand = SmoothedPath(path, method, check_path(path, self.free,
                                                     curvature_outside=False), margin, poly)
        logger.debug("smoothing %s margin %.4g: free=%s kappa=%.3g length=%.4f", method,
                     margin, cand.check.collision_free, cand.check.max_curvature_per_m,
                     cand.check.length_m)
        if cand.check.collision_free:
            self.found.append(cand)
            key = self.score(cand)
            if not key[0] or (not rate_bound and not key[1]
                              and cand.check.length_m <= self.max_length_m):
                return cand
        return None

    def best(self) -> SmoothedPath:
        """The best candidate so far (the first of equal ones); needs at least one."""
        return min(self.found, key=self.score)

    def admissible(self) -> SmoothedPath | None:
        """The shortest candidate within every bound (length included), if any."""
        within = [c for c in self.found if not self.score(c)[0]]
        return min(within, key=self.score) if within else None


def _circle_repair(pts: np.ndarray, candidates: _Candidates, max_curvature_per_m: float,
                   start_heading_rad: float | None, replan: Replan | None = None
                   ) -> SmoothedPath | None:
    """The first tangent-circle repair within the bounds, trying radii smallest first.

    With a start heading and a ``replan``, when no radius passes with the polyline's
    own corners, the corners are re-planned from the end of the lead-in turn
    (:func:`~wmr_opt.planning.smoothing.tangent_circles.replanned_lead_in_path`) and
    the radii are tried again.
    """
    rate = candidates.max_curvature_rate_per_m2 / TUNING.rate_factor
    budget = WorkBudget(min(candidates.work.evaluations,
                            TUNING.circle_budget_evaluations if start_heading_rad is None
                            else TUNING.heading_budget_evaluations))
    try:
        return _radii(pts, candidates, max_curvature_per_m, start_heading_rad, replan,
                      budget, rate)
    finally:
        candidates.work.spend(budget.spent)


def _radii(pts: np.ndarray, candidates: _Candidates, max_curvature_per_m: float,
           start_heading_rad: float | None, replan: Replan | None, budget: WorkBudget,
           rate: float) -> SmoothedPath | None:
    """The radius loop of :func:`_circle_repair` within ``budget``."""

    def plain(radius: float) -> tuple[ArcLengthPath, np.ndarray] | None:
        path = tangent_circle_path(pts, radius, start_heading_rad=start_heading_rad,
                                   max_curvature_rate_per_m2=rate, budget=budget)
        return None if path is None else (path, pts)

    builders: list[Callable[[float], tuple[ArcLengthPath, np.ndarray] | None]] = [plain]
    if start_heading_rad is not None and replan is not None:
        heading, again = start_heading_rad, replan
        builders.append(lambda radius: replanned_lead_in_path(
            pts, radius, heading, lambda p: again(0.0, p), max_curvature_rate_per_m2=rate,
            budget=budget))
    for build in builders:
        for factor in TUNING.circle_radius_factors:
            if budget.exhausted:
                logger.info("smoothing: the tangent-circle repair's optimiser budget (%.0f "
                            "evaluations) is spent; the margin re-plans next", budget.spent)
                return None
            built = build(factor / max_curvature_per_m)
            if built is None:
                continue
            path, poly = built
            if leaves_free_space(path, candidates.free):
                continue  # rejected by the verification for that alone (cheap test)
            if factor != TUNING.circle_radius_factors[-1] \
                    and exceeds_curvature(path, max_curvature_per_m):
                continue  # the fit overshoots the bound: a larger radius next (cheap test)
            done = candidates.consider(path, Method.CIRCLES, 0.0, poly)
            if done:
                return done
    return None


def _margin_repair(candidates: _Candidates, replan: Replan, margins_m: tuple[float, ...],
                   start: tuple[float, float], min_radius_m: float,
                   start_heading_rad: float | None, rate: float) -> bool:
    """Re-plan with each margin and fillet; ``True`` at the first result within both bounds.

    With a start heading, lead-in arcs of three radii turning either way are tried, and
    the re-plan starts where the arc ends (:func:`_aim_lead_in`); each polyline is
    filleted with and without merging close corner chains; ``rate`` is the clothoids'
    ``|d kappa / ds|`` [1/m^2] (``inf``: arcs, curvature steps).
    """
    for margin in margins_m:
        if candidates.work.exhausted and candidates.found:
            logger.info("smoothing: the query's work budget is spent; margins from %.4g m "
                        "not tried", margin)
            return False
        first = replan(margin, start)
        if first is None:
            continue
        options = [(min_radius_m, False)]
        if start_heading_rad is not None:
            options = [(r, rev) for r in (min_radius_m, min_radius_m / 2, min_radius_m / 8)
                       for rev in (False, True)]
        for lead, reverse in options:
            poly = first
            if start_heading_rad is not None:
                poly = _aim_lead_in(first, start_heading_rad, lead,
                                    lambda p, m=margin: replan(m, p), reverse, rate=rate)
            merges = start_heading_rad is not None or merges_chains(poly, min_radius_m)
            # with and without merged chains (the same fillet when nothing merges)
            for merge_radius in (min_radius_m, 0.0) if merges else (min_radius_m,):
                try:
                    path = fillet_path(poly, margin, start_heading_rad, lead,
                                       reverse_turn=reverse, min_radius_m=merge_radius,
                                       max_curvature_rate_per_m2=rate)
                except GeometryError:
                    continue
                candidates.work.spend(TUNING.fillet_evaluations_per_m * path.length_m)
                if candidates.consider(path, Method.FILLET, margin, clean_polyline(poly)):
                    return True
    return False


def _within_curvature(candidates: _Candidates) -> bool:
    """Some candidate so far is within the curvature bound."""
    return any(not candidates.score(c)[1] for c in candidates.found)


def smooth(polyline: np.ndarray, free: FreeSpace,
           replan: Callable[[float, tuple[float, float]], np.ndarray | None] | None = None,
           start_heading_rad: float | None = None, max_curvature_per_m: float = 10.0,
           margins_m: tuple[float, ...] | None = None,
           max_length_ratio: float = TUNING.max_length_ratio,
           max_curvature_rate_per_m2: float = TUNING.default_max_curvature_rate_per_m2
           ) -> SmoothedPath:
    """Smooth a shortest polyline, verify it, and repair it until it is collision-free.

    Parameters
    ----------
    polyline : numpy.ndarray
        ``(k, 2)`` shortest path [m].
    free : FreeSpace
        The free space it must stay in.
    replan : callable, optional
        ``replan(margin_m, start)`` returns the shortest polyline from ``start`` to the
        goal with obstacles grown by ``margin_m`` more, or ``None`` if there is none;
        without it only the cubic spline and the tangent-circle repair are tried.
    start_heading_rad : float, optional
        Heading at the start [rad].
    max_curvature_per_m : float
        Curvature bound [1/m].
    margins_m : tuple of float, optional
        Margins to try, in order; by default derived from the sharpest corner so that
        fillets of radius ``1 / max_curvature_per_m`` fit, then larger and smaller ones.
    max_length_ratio : float
        Bound on the smoothed length relative to the given polyline
        (``TUNING.max_length_ratio``).
    max_curvature_rate_per_m2 : float
        Bound on ``|d kappa / ds|`` [1/m^2] of the repairs, whose lines join their arcs
        through clothoids (curvature-continuous). The paper's cubic spline is
        curvature-continuous already and is accepted on the other bounds alone (its
        rate is reported in the check).

    Returns
    -------
    SmoothedPath
        The cubic spline or the tangent-circle repair if collision-free, within the
        curvature bound and within a tenth of the allowed excess length; else the
        shortest of the candidates tried until the first margin re-plan within all
        bounds. Without a candidate within every bound (collision-free, curvature,
        rate and length), smooth legs joined by stops and turns on the spot at the
        corners no leg within the bounds rounds (method ``"stops"``, see
        :mod:`.stops`). When no candidate is collision-free, the polyline itself
        (method ``"polyline"``, see :func:`polyline_fallback`).

    Raises
    ------
    GeometryError
        If the polyline has fewer than 2 distinct points.

    Notes
    -----
    BLAS runs on one thread during the call: SLSQP's LAPACK calls are tiny, and a
    thread pool on a busy machine made them up to 100x slower.
    """
    with threadpool_limits(1, user_api="blas"):
        return _smooth(polyline, free, replan, start_heading_rad, max_curvature_per_m,
                       margins_m, max_length_ratio, max_curvature_rate_per_m2)


def _smooth(polyline: np.ndarray, free: FreeSpace, replan: Replan | None,
            start_heading_rad: float | None, max_curvature_per_m: float,
            margins_m: tuple[float, ...] | None, max_length_ratio: float,
            max_curvature_rate_per_m2: float, stops: bool = True) -> SmoothedPath:
    """The body of :func:`smooth` (same parameters and result).

    With ``stops=False`` (a leg of :func:`_with_stops`) the best collision-free
    candidate is returned when none is within every bound, as the caller checks.
    """
    pts = clean_polyline(polyline)
    if len(pts) < 2:
        raise GeometryError("smoothing: the path has fewer than 2 distinct points")
    poly_length = float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))
    work = WorkBudget(TUNING.margin_budget_evaluations + (TUNING.circle_budget_evaluations
                                                          if start_heading_rad is None
                                                          else TUNING.heading_budget_evaluations))
    query = _Query(pts, free, replan, start_heading_rad, max_curvature_per_m, margins_m,
                   max_length_ratio, max_curvature_rate_per_m2, stops, work,
                   _Candidates(free, max_curvature_per_m, max_length_ratio * poly_length,
                               max_curvature_rate_per_m2, work),
                   # a local repair this close to the polyline is taken without the re-plans
                   (1.0 + TUNING.near_fraction * (max_length_ratio - 1.0)) * poly_length)
    for step in CHOOSER:
        found = step.candidates(query)
        if found is not None:
            return found
    raise AssertionError("the chooser's last step always returns")  # pragma: no cover


@dataclass
class _Query:
    """One :func:`smooth` query as the chooser's steps see it (see :func:`smooth`).

    ``work`` is the query's whole work budget, ``candidates`` the collision-free paths
    verified so far and ``near_length_m`` the length [m] up to which a tangent-circle
    repair is taken without trying the margin re-plans.
    """

    pts: np.ndarray
    free: FreeSpace
    replan: Replan | None
    start_heading_rad: float | None
    max_curvature_per_m: float
    margins_m: tuple[float, ...] | None
    max_length_ratio: float
    max_curvature_rate_per_m2: float
    stops: bool
    work: WorkBudget
    candidates: _Candidates
    near_length_m: float

    @property
    def start(self) -> tuple[float, float]:
        """The polyline's first point [m]."""
        return (float(self.pts[0][0]), float(self.pts[0][1]))

    @property
    def min_radius_m(self) -> float:
        """Fillet and lead-in radius [m] (``TUNING.radius_factor`` / max curvature)."""
        return TUNING.radius_factor / self.max_curvature_per_m


@dataclass(frozen=True)
class _CubicSpline:
    """The paper's cubic spline, returned when verified within the bounds but the rate."""

    method: Method = Method.CUBIC

    def candidates(self, query: _Query) -> SmoothedPath | None:
        """The spline if within the bounds (``|d kappa / ds|`` not deciding)."""
        return query.candidates.consider(cubic_spline(query.pts, query.start_heading_rad),
                                         self.method, 0.0, query.pts, rate_bound=False)


@dataclass(frozen=True)
class _StraightLine:
    """A straight line without a start heading is the best path there is.

    The cubic spline through its ends is that line and failed only the sampled check
    (a line along an obstacle edge): the polyline is returned.
    """

    method: Method = Method.POLYLINE

    def candidates(self, query: _Query) -> SmoothedPath | None:
        """The polyline of a 2-point query without a start heading."""
        if len(query.pts) == 2 and query.start_heading_rad is None:
            return polyline_fallback(query.pts, query.free)
        return None


@dataclass(frozen=True)
class _TangentCircles:
    """The local repair: each corner group rounded from outside, nothing else moves."""

    method: Method = Method.CIRCLES

    def candidates(self, query: _Query) -> SmoothedPath | None:
        """The first repair within the bounds, if within ``query.near_length_m``."""
        done = _circle_repair(query.pts, query.candidates, query.max_curvature_per_m,
                              query.start_heading_rad, query.replan)
        return done if done and done.check.length_m <= query.near_length_m else None


@dataclass(frozen=True)
class _MarginFillets:
    """The margin re-plans, filleted; then the shortest candidate within every bound.

    The re-plans stop at the first fillet within all bounds; without a curvature-
    continuous one within the curvature bound, arc fillets (curvature steps, reported
    by the check's rate and jump) are tried too. Then the shortest candidate of any
    method within every bound (with a start heading, else within the lead-in's
    allowance) is the result.
    """

    method: Method = Method.FILLET

    def candidates(self, query: _Query) -> SmoothedPath | None:
        """The shortest admissible candidate once the re-plans' fillets are in."""
        candidates = query.candidates
        candidates.work = WorkBudget(min(query.work.evaluations,
                                         TUNING.margin_budget_evaluations))
        margins_m = query.margins_m
        if margins_m is None:
            margins_m = _default_margins(query.pts, query.min_radius_m)
        if query.replan is not None:  # stops at the first re-plan within all bounds
            args = (candidates, query.replan, margins_m, query.start, query.min_radius_m,
                    query.start_heading_rad)
            rate = query.max_curvature_rate_per_m2 / TUNING.rate_factor
            if not _margin_repair(*args, rate) and not _within_curvature(candidates):
                logger.info("smoothing: no curvature-continuous repair within %.3g 1/m; "
                            "trying arc fillets", query.max_curvature_per_m)
                _margin_repair(*args, math.inf)
        chosen = candidates.admissible()
        if chosen is None and query.start_heading_rad is not None:
            chosen = _within_lead_in_allowance(candidates, query.pts,
                                               query.start_heading_rad,
                                               query.max_curvature_per_m)
        return chosen


@dataclass(frozen=True)
class _Stops:
    """Without a candidate within every bound: stops and turns on the spot where needed.

    A leg of the stops' split (``query.stops`` false) is only a trial: the best
    collision-free candidate is its result, its caller deciding.
    """

    method: Method = Method.STOPS

    def candidates(self, query: _Query) -> SmoothedPath | None:
        """Smooth legs and stops, or a leg's best candidate; ``None`` without any."""
        candidates = query.candidates
        if not candidates.found:
            return None
        if not query.stops:
            return candidates.best()
        logger.warning("smoothing: no smooth path within every bound (curvature %.3g 1/m, "
                       "rate %.3g 1/m^2, length %.4g x the polyline's); stops and turns on "
                       "the spot where needed", query.max_curvature_per_m,
                       query.max_curvature_rate_per_m2, query.max_length_ratio)
        return _with_stops(query.pts, query.free, query.start_heading_rad,
                           query.max_curvature_per_m, query.max_length_ratio,
                           query.max_curvature_rate_per_m2)


@dataclass(frozen=True)
class _Polyline:
    """No collision-free smooth path: the polyline, driven with stops at its corners."""

    method: Method = Method.POLYLINE

    def candidates(self, query: _Query) -> SmoothedPath | None:
        """The polyline (always a result)."""
        logger.log(logging.WARNING if query.stops else logging.DEBUG,
                   "smoothing: no collision-free smooth path; the polyline is driven with "
                   "stops and turns on the spot at its %d corner(s)", len(query.pts) - 2)
        return polyline_fallback(query.pts, query.free)


#: The chooser: its steps in order; the first result one gives is the smoothed path.
CHOOSER: tuple[Strategy, ...] = (_CubicSpline(), _StraightLine(), _TangentCircles(),
                                 _MarginFillets(), _Stops(), _Polyline())


def lead_in_allowance_m(pts: np.ndarray, start_heading_rad: float,
                        max_curvature_per_m: float) -> float:
    """Length a start heading may add beyond the length bound [m]: ``|turn| / kappa_max``.

    The path must first turn from the start heading to the first leg; on a circle of
    radius ``1 / kappa_max`` that turn is ``|turn| / kappa_max`` long, about what it
    adds to the polyline's length at most (less where the turn cuts the corner).
    """
    leg = pts[1] - pts[0]
    turn = float(wrap_angle(math.atan2(leg[1], leg[0]) - start_heading_rad))
    return abs(turn) / max_curvature_per_m


def _within_lead_in_allowance(candidates: _Candidates, pts: np.ndarray,
                              start_heading_rad: float, max_curvature_per_m: float
                              ) -> SmoothedPath | None:
    """The shortest candidate within the bounds with the start heading's allowance.

    Without a candidate within every bound, one within the curvature and rate bounds
    and within the length bound plus :func:`lead_in_allowance_m` (the lead-in turn's
    length) is taken before stopping to turn on the spot at the start.
    """
    bound = candidates.max_length_m + lead_in_allowance_m(pts, start_heading_rad,
                                                          max_curvature_per_m)
    within = [c for c in candidates.found
              if within_bounds(c.check, candidates.max_curvature_per_m, bound,
                               candidates.max_curvature_rate_per_m2)]
    return min(within, key=candidates.score) if within else None


def within_bounds(check: PathCheck, max_curvature_per_m: float, max_length_m: float,
                  max_curvature_rate_per_m2: float) -> bool:
    """The check is collision-free and within the curvature, rate and length bounds."""
    return bool(check.collision_free and check.max_curvature_per_m <= max_curvature_per_m
                and check.max_curvature_rate_per_m2 <= max_curvature_rate_per_m2
                and check.length_m <= max_length_m)


def _with_stops(pts: np.ndarray, free: FreeSpace, start_heading_rad: float | None,
                max_curvature_per_m: float, max_length_ratio: float,
                max_curvature_rate_per_m2: float) -> SmoothedPath:
    """Smooth legs within every bound, stops at the corners between (:mod:`.stops`).

    Each leg is smoothed by the spline and the tangent-circle repair (its ends are
    corners on the obstacles, where a margin re-plan cannot start) and kept only
    within every bound, its length within ``max_length_ratio`` of its own polyline's.
    """

    def leg(points: np.ndarray, heading: float | None
            ) -> tuple[ArcLengthPath, PathCheck] | None:
        out = _smooth(points, free, None, heading, max_curvature_per_m, None,
                      max_length_ratio, max_curvature_rate_per_m2, stops=False)
        length = float(np.sum(np.hypot(*np.diff(points, axis=0).T)))
        if out.method == Method.POLYLINE and (len(points) > 2 or heading is not None):
            return None  # corners (or a start heading) the polyline would stop for
        if not within_bounds(out.check, max_curvature_per_m, max_length_ratio * length,
                             max_curvature_rate_per_m2):
            return None
        return out.path, out.check

    def straight(points: np.ndarray) -> tuple[ArcLengthPath, PathCheck]:
        out = polyline_fallback(points, free)
        return out.path, out.check

    split = split_at_stops(pts, start_heading_rad, leg, straight)
    return SmoothedPath(split.path, Method.STOPS, split.check, 0.0, pts, split.stops)


def polyline_fallback(polyline: np.ndarray, free: FreeSpace) -> SmoothedPath:
    """The polyline itself, for when no smooth path is verified collision-free.

    The shortest polyline is valid by the planner's exact predicates, but a smooth path
    near it may fail the sampled check by rounding (a query along an obstacle edge) or
    have no room to turn. The fallback's path is the polyline's lines, each sampled
    and fitted exactly (a straight line is its own quintic); with corners the robot
    stops at each and turns on the spot (see
    :func:`~wmr_opt.planning.pipeline.plan_path`), the fitted ``path`` then only
    describing where it goes.

    Parameters
    ----------
    polyline : numpy.ndarray
        ``(k, 2)`` cleaned polyline [m], ``k >= 2``.
    free : FreeSpace
        The free space. The check's containment and clearance are those of the
        polyline's own segments (exact); curvature and rate those of the fitted path.

    Returns
    -------
    SmoothedPath
        Method ``"polyline"``, margin 0.
    """
    pts = clean_polyline(polyline)
    seg = np.diff(pts, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    pieces = [Piece(a, d / n, float(n), 0.0) for a, d, n in zip(pts[:-1], seg, lengths,
                                                                strict=True)]
    path = pieces_path(pieces, pts[-1], 0.005)
    sampled = check_path(path, free)
    region = free.region
    shapely.prepare(region)
    exact = LineString(pts)  # the polyline's own segments, by GEOS's exact predicates
    inside = bool(region.covers(exact))
    clearance = float(np.min(free.distance_to_boundary(pts))) if inside \
        else sampled.min_clearance_m
    check = dataclasses.replace(sampled, collision_free=inside, min_clearance_m=clearance)
    return SmoothedPath(path, Method.POLYLINE, check, 0.0, pts)
