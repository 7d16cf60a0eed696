"""Fillet repair: round every corner of a (margin re-planned) polyline with a turn.

Each corner of the polyline is rounded with a fillet -- clothoid, arc, clothoid
(:func:`corner_turn`; an arc alone without a rate bound) -- whose deviation from the
corner is at most the re-plan margin -- so, on a polyline planned with obstacles grown
by that margin, the fillet stays in the free space -- and whose radius is the largest
that fits between neighbouring fillets. An optional start heading is honoured with a
lead-in arc ending in a clothoid (:func:`lead_in_arc`).
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import LineString

from wmr_opt.errors import GeometryError
from wmr_opt.planning.smoothing.constants import TUNING
from wmr_opt.planning.smoothing.pieces import (
    HalfTurn,
    Piece,
    half_turn,
    left_normal,
    pieces_path,
    turn_pieces,
)
from wmr_opt.planning.smoothing.spline import clean_polyline, polyline_turns
from wmr_opt.trajectory import ArcLengthPath


def lead_in_arc(start: np.ndarray, heading: float, target: np.ndarray, radius: float,
                reverse_turn: bool = False, rate_per_m2: float = math.inf
                ) -> tuple[list[Piece], np.ndarray] | None:
    """Turn from ``start`` tangent to ``heading`` until the tangent points at ``target``.

    The turn is an arc, then (with a finite ``rate_per_m2``) a clothoid down to
    curvature 0; it turns towards the target, or away from it (the long way round) with
    ``reverse_turn``.

    Parameters
    ----------
    start : numpy.ndarray
        ``(2,)`` start point [m].
    heading : float
        Tangent direction at the start [rad].
    target : numpy.ndarray
        ``(2,)`` point the turn's end tangent points at [m].
    radius : float
        Arc radius [m].
    reverse_turn : bool
        Turn away from the target.
    rate_per_m2 : float
        ``|d kappa / ds|`` of the clothoid [1/m^2]; ``inf`` ends on the arc.

    Returns
    -------
    tuple or None
        The pieces (an empty list if the heading already points at the target) and the
        end point [m]; ``None`` if the target lies inside the turn's circle, or the
        heading turns by less than the clothoid.
    """
    h = np.array([math.cos(heading), math.sin(heading)])
    to = target - start
    cross = h[0] * to[1] - h[1] * to[0]
    if cross == 0.0 and h @ to > 0:
        return [], start
    sigma = 1.0 if cross >= 0 else -1.0
    if reverse_turn:
        sigma = -sigma
    half = half_turn(radius, rate_per_m2)
    centre = start + sigma * radius * left_normal(h)
    D = target - centre
    dist = float(np.hypot(*D))
    if dist <= half.y_centre:
        return None
    lam = math.sqrt(dist * dist - half.y_centre ** 2)
    if lam < half.x_centre:
        return None
    theta = math.atan2(D[1], D[0]) - math.atan2(-sigma * half.y_centre, lam)
    t = np.array([math.cos(theta), math.sin(theta)])
    end = centre - sigma * half.y_centre * left_normal(t) + half.x_centre * t
    sweep = (sigma * (theta - heading)) % (2 * math.pi)
    if sweep < half.turn:
        return None
    return turn_pieces(start, h, sigma, half, sweep, lead_in=False), end


def _merge_chains(pts: np.ndarray, min_radius_m: float,
                  max_turn_rad: float = math.radians(150)) -> tuple[np.ndarray, np.ndarray]:
    """Merge runs of close same-direction corners into one virtual corner.

    A grown obstacle's corner is a chain of small turns a few centimetres apart; a
    fillet of the minimum radius does not fit between them, but one fillet around
    the whole chain does. The virtual corner is where the chain's incoming and
    outgoing lines meet; its *slack* is its distance to the original polyline, which a
    fillet may use in addition to the margin (the result is verified anyway).

    Returns
    -------
    points, slack
        The merged polyline and each vertex's slack [m] (0 for original vertices).
    """
    original = LineString(pts)
    pts = pts.copy()
    merged = np.zeros(len(pts), dtype=bool)
    changed = True
    while changed and len(pts) > 3:
        changed = False
        seg_len, unit, turn = polyline_turns(pts)
        for i in range(1, len(pts) - 2):
            j = i + 1  # merge corners i and j if no minimum fillet fits between them
            if turn[i] == 0 or np.sign(turn[i]) != np.sign(turn[j]):
                continue
            need = min_radius_m * (math.tan(abs(turn[i]) / 2) + math.tan(abs(turn[j]) / 2))
            if need <= seg_len[i] or abs(turn[i] + turn[j]) > max_turn_rad:
                continue
            u, w = unit[i - 1], unit[j]
            den = u[0] * w[1] - u[1] * w[0]
            if den == 0.0:
                continue
            d = pts[j + 1] - pts[i - 1]
            t = (d[0] * w[1] - d[1] * w[0]) / den
            apex = pts[i - 1] + t * u
            pts = np.vstack([pts[:i], apex[None], pts[j + 1:]])
            merged = np.concatenate([merged[:i], [True], merged[j + 1:]])
            changed = True
            break
    slack = np.zeros(len(pts))
    for i in np.nonzero(merged)[0]:
        slack[i] = original.distance(shapely.points(pts[i]))
    return pts, slack


def merges_chains(points: np.ndarray, min_radius_m: float) -> bool:
    """Whether :func:`fillet_path` (without a start heading) merges corner chains.

    Parameters
    ----------
    points : numpy.ndarray
        ``(k, 2)`` polyline [m].
    min_radius_m : float
        The wanted fillet radius [m] (``min_radius_m`` of :func:`fillet_path`).

    Returns
    -------
    bool
        ``False`` when no run of corners is merged: the fillet is then the same as
        with ``min_radius_m=0``.
    """
    pts = clean_polyline(points)
    return len(pts) >= 2 and len(_merge_chains(pts, min_radius_m)[0]) != len(pts)


def fillet_path(points: np.ndarray, max_deviation_m: float,
                start_heading_rad: float | None = None, lead_in_radius_m: float = 0.1,
                spacing_m: float = 0.005, reverse_turn: bool = False,
                min_radius_m: float = 0.0,
                max_curvature_rate_per_m2: float = TUNING.default_max_curvature_rate_per_m2
                ) -> ArcLengthPath:
    """Round every corner of a polyline with a fillet turn deviating <= a bound.

    Parameters
    ----------
    points : numpy.ndarray
        ``(k, 2)`` polyline [m].
    max_deviation_m : float
        Largest distance between a fillet and its corner [m].
    start_heading_rad : float, optional
        Tangent direction at the start [rad], honoured with a lead-in arc.
    lead_in_radius_m : float
        Radius of that lead-in arc [m].
    spacing_m : float
        Arc-length spacing of the samples fitted by the quintic spline [m].
    reverse_turn : bool
        Turn the lead-in away from the first corner (the long way round).
    min_radius_m : float
        Wanted fillet radius [m]: runs of corners too close for it are merged first.
    max_curvature_rate_per_m2 : float
        ``|d kappa / ds|`` of the clothoids joining lines and arcs [1/m^2] (``inf``:
        arcs only, curvature steps). Where a turn's deviation or legs leave no room
        for clothoids of this rate, steeper ones are used (the verification reports it).

    Returns
    -------
    ArcLengthPath
        The filleted path; not verified (see
        :func:`~wmr_opt.planning.smoothing.check_path`).

    Raises
    ------
    GeometryError
        If the polyline has fewer than 2 distinct points or the lead-in arc does not
        fit before the first corner.
    """
    pts = clean_polyline(points)
    if len(pts) < 2:
        raise GeometryError("smoothing: the path has fewer than 2 distinct points")
    pieces: list[Piece] = []
    if start_heading_rad is not None:
        lead = lead_in_arc(pts[0], start_heading_rad, pts[1], lead_in_radius_m, reverse_turn,
                           max_curvature_rate_per_m2)
        if lead is None:
            raise GeometryError("smoothing: lead-in arc does not fit before the first corner")
        pieces, new_start = lead
        pts = clean_polyline(np.vstack([new_start, pts[1:]]))
    pts, slack = _merge_chains(pts, min_radius_m)
    unit, radius, tangent, turn = _fillet_radii(pts, slack, max_deviation_m,
                                                max_curvature_rate_per_m2)
    pieces += _fillet_pieces(pts, unit, radius, tangent, turn, max_curvature_rate_per_m2)
    return pieces_path(pieces, pts[-1], spacing_m)


def corner_turn(turn_rad: float, radius_m: float, rate_per_m2: float) -> HalfTurn:
    """The clothoids of a symmetric turn by ``turn_rad`` on an arc of ``radius_m``.

    Each clothoid is ``1 / (radius rate)`` long, or shorter (steeper) when the two
    would turn by more than ``turn_rad``: then the turn is two clothoids and no arc.

    Parameters
    ----------
    turn_rad : float
        ``|turn|`` [rad].
    radius_m : float
        Arc radius [m], > 0.
    rate_per_m2 : float
        Wanted ``|d kappa / ds|`` [1/m^2] (``inf``: no clothoids).

    Returns
    -------
    HalfTurn
        The clothoid of each end of the turn.
    """
    if math.isinf(rate_per_m2):
        return half_turn(radius_m, rate_per_m2)
    return half_turn(radius_m, rate_per_m2,
                     min(1.0 / (radius_m * rate_per_m2), radius_m * turn_rad))


def _turn_size(turn_rad: float, radius_m: float, rate_per_m2: float) -> tuple[float, float]:
    """Tangent length and deviation from the corner [m] of a symmetric turn."""
    half = corner_turn(turn_rad, radius_m, rate_per_m2)
    tangent = half.y_centre * math.tan(turn_rad / 2) + half.x_centre
    return tangent, half.y_centre / math.cos(turn_rad / 2) - radius_m


def _fit_radius(turn_rad: float, allowed_m: float, share_m: float, r_arc: float,
                rate_per_m2: float, iterations: int = 48) -> float:
    """Largest radius <= ``r_arc`` whose turn deviates <= ``allowed_m`` and fits ``share_m``.

    The clothoids make a turn longer and deeper than the arc of the same radius, so
    the arc's radius ``r_arc`` bounds it; the rest is a bisection.
    """
    if math.isinf(rate_per_m2) or r_arc <= 0.0:
        return r_arc
    tangent, dev = _turn_size(turn_rad, r_arc, rate_per_m2)
    if tangent <= share_m and dev <= allowed_m:
        return r_arc
    lo, hi = 0.0, r_arc
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        tangent, dev = _turn_size(turn_rad, mid, rate_per_m2)
        if tangent <= share_m and dev <= allowed_m:
            lo = mid
        else:
            hi = mid
    return lo


def _fillet_radii(pts: np.ndarray, slack: np.ndarray, max_deviation_m: float,
                  rate_per_m2: float = math.inf
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Fillet radius at every vertex: the largest within the deviation and the legs.

    A fillet arc of radius ``r`` at a turn ``th`` deviates ``r (sec(th / 2) - 1)`` from
    its corner, at most ``TUNING.deviation_use`` of ``max_deviation_m`` plus the vertex's
    slack; its tangent length ``r tan(th / 2)`` may use half of each leg (all of the
    first and last legs). With a finite ``rate_per_m2`` the fillet is a clothoid, arc,
    clothoid turn (:func:`corner_turn`), deeper and longer than the arc, and its radius
    is found by bisection under the same two limits.

    Returns
    -------
    unit, radius, tangent, turn
        ``(k - 1, 2)`` segment directions, and per vertex the radius [m] (0 where
        there is no fillet), the tangent length (corner to the start of the turn) [m]
        and the signed turn [rad].
    """
    seg = np.diff(pts, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    unit = seg / seg_len[:, None]
    k = len(pts)
    radius = np.zeros(k)
    tangent = np.zeros(k)
    turn = np.zeros(k)
    for i in range(1, k - 1):
        u, w = unit[i - 1], unit[i]
        ang = math.atan2(u[0] * w[1] - u[1] * w[0], float(u @ w))
        turn[i] = ang
        th = abs(ang)
        tan_half = math.tan(th / 2)
        sec_m1 = 1.0 / math.cos(th / 2) - 1.0
        # 10 % of the margin is left free for the quintic fit's small departures.
        allowed = TUNING.deviation_use * max_deviation_m + slack[i]
        r_dev = allowed / sec_m1 if sec_m1 > 0 else math.inf
        share_in = seg_len[i - 1] * (1.0 if i == 1 else 0.5)
        share_out = seg_len[i] * (1.0 if i == k - 2 else 0.5)
        share = min(share_in, share_out)
        r_fit = share / tan_half if tan_half > 0 else math.inf
        r = min(r_dev, r_fit)
        if not math.isfinite(r):
            continue
        radius[i] = _fit_radius(th, allowed, share, r, rate_per_m2)
        if radius[i] > 0.0:
            tangent[i] = _turn_size(th, radius[i], rate_per_m2)[0]
    return unit, radius, tangent, turn


def _fillet_pieces(pts: np.ndarray, unit: np.ndarray, radius: np.ndarray,
                   tangent: np.ndarray, turn: np.ndarray, rate_per_m2: float = math.inf
                   ) -> list[Piece]:
    """The lines between the fillets and the fillet turns, from the first vertex to the last."""
    pieces: list[Piece] = []
    k = len(pts)
    cursor = pts[0]
    for i in range(1, k):
        t_in = tangent[i] if i < k - 1 else 0.0
        end_line = pts[i] - t_in * unit[i - 1]
        length = float(np.hypot(*(end_line - cursor)))
        if length > 0:
            pieces.append(Piece(cursor, unit[i - 1], length, 0.0))
        cursor = end_line
        if i < k - 1 and radius[i] > 0 and turn[i] != 0:
            sigma = math.copysign(1.0, turn[i])
            half = corner_turn(abs(turn[i]), radius[i], rate_per_m2)
            pieces += turn_pieces(cursor, unit[i - 1], sigma, half, abs(turn[i]))
            cursor = pts[i] + t_in * unit[i]
    return pieces
