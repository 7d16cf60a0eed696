"""Fillet repair: round every corner of a (margin re-planned) polyline with an arc.

Each corner of the polyline is rounded with a circular fillet whose deviation from the
corner is at most the re-plan margin -- so, on a polyline planned with obstacles grown
by that margin, the fillet stays in the free space -- and whose radius is the largest
that fits between neighbouring fillets. An optional start heading is honoured with a
lead-in arc (:func:`lead_in_arc`).
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import LineString

from wmr_opt.errors import GeometryError
from wmr_opt.planning.smoothing.pieces import Piece, left_normal, pieces_path
from wmr_opt.planning.smoothing.spline import clean_polyline, polyline_turns
from wmr_opt.trajectory import ArcLengthPath

#: Fraction of the margin a fillet may use (the rest absorbs the spline fit's error).
DEVIATION_USE = 0.9


def lead_in_arc(start: np.ndarray, heading: float, target: np.ndarray, radius: float,
                reverse_turn: bool = False) -> tuple[list[Piece], np.ndarray] | None:
    """Arc from ``start`` tangent to ``heading`` until the tangent points at ``target``.

    The arc turns towards the target, or away from it (the long way round) with
    ``reverse_turn``.

    Parameters
    ----------
    start : numpy.ndarray
        ``(2,)`` start point [m].
    heading : float
        Tangent direction at the start [rad].
    target : numpy.ndarray
        ``(2,)`` point the arc's end tangent points at [m].
    radius : float
        Arc radius [m].
    reverse_turn : bool
        Turn away from the target.

    Returns
    -------
    tuple or None
        The arc (an empty list if the heading already points at the target) and its end
        point [m]; ``None`` if the target lies inside the arc's circle.
    """
    h = np.array([math.cos(heading), math.sin(heading)])
    to = target - start
    cross = h[0] * to[1] - h[1] * to[0]
    if cross == 0.0 and h @ to > 0:
        return [], start
    sigma = 1.0 if cross >= 0 else -1.0
    if reverse_turn:
        sigma = -sigma
    centre = start + sigma * radius * left_normal(h)
    D = target - centre
    dist = float(np.hypot(*D))
    if dist <= radius:
        return None
    lam = math.sqrt(dist * dist - radius * radius)
    theta = math.atan2(D[1], D[0]) - math.atan2(-sigma * radius, lam)
    t = np.array([math.cos(theta), math.sin(theta)])
    tangent_point = centre - sigma * radius * left_normal(t)
    a0 = math.atan2(*(start - centre)[::-1])
    a1 = math.atan2(*(tangent_point - centre)[::-1])
    sweep = (sigma * (a1 - a0)) % (2 * math.pi)
    return [Piece(start, h, radius * sweep, sigma / radius)], tangent_point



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


def fillet_path(points: np.ndarray, max_deviation_m: float,
                start_heading_rad: float | None = None, lead_in_radius_m: float = 0.1,
                spacing_m: float = 0.005, reverse_turn: bool = False,
                min_radius_m: float = 0.0) -> ArcLengthPath:
    """Round every corner of a polyline with a circular fillet deviating <= a bound.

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
        lead = lead_in_arc(pts[0], start_heading_rad, pts[1], lead_in_radius_m, reverse_turn)
        if lead is None:
            raise GeometryError("smoothing: lead-in arc does not fit before the first corner")
        pieces, new_start = lead
        pts = clean_polyline(np.vstack([new_start, pts[1:]]))
    pts, slack = _merge_chains(pts, min_radius_m)
    unit, radius, tan_half, turn = _fillet_radii(pts, slack, max_deviation_m)
    pieces += _fillet_pieces(pts, unit, radius, tan_half, turn)
    return pieces_path(pieces, pts[-1], spacing_m)


def _fillet_radii(pts: np.ndarray, slack: np.ndarray, max_deviation_m: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Fillet radius at every vertex: the largest within the deviation and the legs.

    A fillet of radius ``r`` at a turn ``th`` deviates ``r (sec(th / 2) - 1)`` from its
    corner, at most :data:`DEVIATION_USE` of ``max_deviation_m`` plus the vertex's slack;
    its tangent length ``r tan(th / 2)`` may use half of each leg (all of the first and
    last legs).

    Returns
    -------
    unit, radius, tan_half, turn
        ``(k - 1, 2)`` segment directions, and per vertex the radius [m] (0 where
        there is no fillet), ``tan(|turn| / 2)`` and the signed turn [rad].
    """
    seg = np.diff(pts, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    unit = seg / seg_len[:, None]
    k = len(pts)
    radius = np.zeros(k)
    tan_half = np.zeros(k)
    turn = np.zeros(k)
    for i in range(1, k - 1):
        u, w = unit[i - 1], unit[i]
        ang = math.atan2(u[0] * w[1] - u[1] * w[0], float(u @ w))
        turn[i] = ang
        th = abs(ang)
        tan_half[i] = math.tan(th / 2)
        sec_m1 = 1.0 / math.cos(th / 2) - 1.0
        # 10 % of the margin is left free for the quintic fit's small departures.
        allowed = DEVIATION_USE * max_deviation_m + slack[i]
        r_dev = allowed / sec_m1 if sec_m1 > 0 else math.inf
        share_in = seg_len[i - 1] * (1.0 if i == 1 else 0.5)
        share_out = seg_len[i] * (1.0 if i == k - 2 else 0.5)
        r_fit = min(share_in, share_out) / tan_half[i] if tan_half[i] > 0 else math.inf
        radius[i] = min(r_dev, r_fit)
        if not math.isfinite(radius[i]):
            radius[i] = 0.0
    return unit, radius, tan_half, turn


def _fillet_pieces(pts: np.ndarray, unit: np.ndarray, radius: np.ndarray,
                   tan_half: np.ndarray, turn: np.ndarray) -> list[Piece]:
    """The lines between the fillets and the fillet arcs, from the first vertex to the last."""
    pieces: list[Piece] = []
    k = len(pts)
    cursor = pts[0]
    for i in range(1, k):
        t_in = radius[i] * tan_half[i] if i < k - 1 else 0.0
        end_line = pts[i] - t_in * unit[i - 1]
        length = float(np.hypot(*(end_line - cursor)))
        if length > 0:
            pieces.append(Piece(cursor, unit[i - 1], length, 0.0))
        cursor = end_line
        if i < k - 1 and radius[i] > 0 and turn[i] != 0:
            sigma = math.copysign(1.0, turn[i])
            pieces.append(Piece(cursor, unit[i - 1], radius[i] * abs(turn[i]),
                                sigma / radius[i]))
            cursor = pts[i] + t_in * unit[i]
    return pieces
