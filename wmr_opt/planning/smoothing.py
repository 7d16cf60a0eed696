"""Smoothing of the shortest polyline into a curvature-bounded path that stays in free space.

The paper's smoother is a cubic spline through the polyline's corners. Every corner
of a shortest path touches an obstacle, so such a spline usually cuts into one; it is
kept as the default and *verified*, and when it leaves the free space (or bends more
than the curvature bound) the path is *repaired*, locally first:

* each run of corners is rounded by a circle of radius slightly above
  ``1 / max_curvature`` whose disk *contains* the corners (the path goes round the
  outside of the obstacle corner instead of cutting it), the path being the chain of
  lines tangent to consecutive circles; the centres are placed by SLSQP to minimise
  the length (:func:`tangent_circle_path`). Only the corners that need room move the
  path, so it stays within a fraction of a percent of the polyline's length. The
  radius is raised in small steps until the fitted path passes the verification.

If that fails (another obstacle in the way of a shifted line, an S-bend too tight for
two circles), the older global repair runs:

1. the polyline is re-planned with obstacles and walls grown by a small extra margin
   ``delta`` (so every point of it is at least ``delta`` from the grown obstacles);
2. each corner of that polyline is rounded with a circular fillet whose deviation from
   the corner is at most ``delta`` -- so the fillet stays in the free space -- and whose
   radius is the largest that fits between neighbouring fillets;
3. an optional start heading is honoured with a lead-in arc;
4. the result is sampled at uniform arc length and fitted with the C4 quintic
   :class:`~wmr_opt.trajectory.ArcLengthPath`, which is verified again.

Verification samples the final path densely (``check_spacing_m``) and checks that the
sampled polyline is covered by the free space (GEOS) and the curvature bound; the
chord between samples departs from the curve by at most ``kappa h^2 / 8`` (5e-6 m at
2 mm and 10 1/m).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString

from wmr_opt.errors import GeometryError
from wmr_opt.planning.geometry import FreeSpace
from wmr_opt.trajectory import ArcLengthPath

logger = logging.getLogger(__name__)

#: Fraction of the margin a fillet may use (the rest absorbs the spline fit's error).
_DEVIATION_USE = 0.9
#: Fillet and lead-in radii are designed this much above 1 / max curvature, for the
#: curvature overshoot of the quintic fit where an arc meets a line.
_RADIUS_FACTOR = 1.25
#: Radii (times 1 / max curvature) tried by the tangent-circle repair, smallest first;
#: the quintic fit overshoots the curvature where an arc meets a line, so the first is
#: usually rejected by the verification and a slightly larger one passes.
_CIRCLE_RADIUS_FACTORS = (1.01, 1.03, 1.06, 1.12, 1.25)
#: A tangent-circle repair within this fraction of the allowed excess length is taken
#: at once; a longer one is compared with the margin re-plans (the shortest wins).
_NEAR_FRACTION = 0.1
#: Sampled curvature maxima above this fraction of the largest are refined.
_PEAK_FRACTION = 0.8


@dataclass(frozen=True)
class PathCheck:
    """Verification of a smoothed path against the free space.

    Attributes
    ----------
    collision_free : bool
        The densely sampled path lies in the closed free space.
    min_clearance_m : float
        Smallest distance of a sample to the grown obstacles or walls [m]; negative
        (minus the deepest sample's distance) when the path leaves the free space.
    max_curvature_per_m : float
        Largest |curvature| over the samples [1/m].
    length_m : float
        Arc length [m].
    """

    collision_free: bool
    min_clearance_m: float
    max_curvature_per_m: float
    length_m: float


@dataclass(frozen=True)
class SmoothedPath:
    """A smoothed path and how it was obtained.

    Attributes
    ----------
    path : ArcLengthPath
        The smooth path, parameterised by arc length.
    method : str
        ``"cubic"`` (the paper's spline passed verification), ``"circles"`` (repaired
        locally by :func:`tangent_circle_path`) or ``"fillet"`` (repaired by re-planning
        with a margin).
    check : PathCheck
        Its verification.
    margin_m : float
        Extra margin of the re-planned polyline (0 for ``"cubic"``) [m].
    polyline : numpy.ndarray
        The polyline that was smoothed, ``(k, 2)`` [m].
    """

    path: ArcLengthPath
    method: str
    check: PathCheck
    margin_m: float
    polyline: np.ndarray


def clean_polyline(points: np.ndarray) -> np.ndarray:
    """Drop consecutive duplicate points and exactly collinear interior points."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    keep = np.ones(len(pts), dtype=bool)
    keep[1:] = np.any(pts[1:] != pts[:-1], axis=1)
    pts = pts[keep]
    if len(pts) < 3:
        return pts
    out = [pts[0]]
    for k in range(1, len(pts) - 1):
        u, w = pts[k] - out[-1], pts[k + 1] - pts[k]
        if u[0] * w[1] - u[1] * w[0] == 0.0 and u @ w > 0:
            continue
        out.append(pts[k])
    out.append(pts[-1])
    return np.array(out)


def _curvature(path: ArcLengthPath, s: np.ndarray) -> np.ndarray:
    d = path.evaluate(s)
    d1, d2 = d[1], d[2]
    speed = np.hypot(d1[..., 0], d1[..., 1])
    return np.abs(d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]) \
        / np.maximum(speed, 1e-12) ** 3


def max_curvature(path: ArcLengthPath, spacing_m: float = 0.0005, refine: int = 32) -> float:
    """Largest |curvature| of a path [1/m], sampled and refined at the peaks.

    The curvature is sampled every ``spacing_m``; around the ``refine`` highest local
    maxima of the samples the peak is located by a bounded scalar search (to 1e-8 m),
    so a narrow curvature bump between samples is not missed. Only maxima above
    ``0.8`` of the sampled maximum are refined: the bumps of the quintic fit are a few
    millimetres wide, so sampling them every 0.5 mm underestimates them by a few
    percent at most (measured: 10.484 sampled vs 10.499 1/m refined).

    Parameters
    ----------
    path : ArcLengthPath
        The path.
    spacing_m : float
        Sampling step [m].
    refine : int
        Number of sampled local maxima refined.
    """
    from scipy.optimize import minimize_scalar

    n = max(16, int(math.ceil(path.length_m / spacing_m)) + 1)
    s = np.linspace(0.0, path.length_m, n)
    curv = _curvature(path, s)
    best = float(np.max(curv))
    peaks = np.nonzero((curv[1:-1] >= curv[:-2]) & (curv[1:-1] >= curv[2:])
                       & (curv[1:-1] >= _PEAK_FRACTION * best))[0] + 1
    peaks = peaks[np.argsort(curv[peaks])[::-1][:refine]]
    for i in peaks:
        res = minimize_scalar(lambda x: -float(_curvature(path, np.array([x]))[0]),
                              bounds=(s[i - 1], s[i + 1]), method="bounded",
                              options={"xatol": 1e-8})
        best = max(best, -float(res.fun))
    return best


def check_path(path: ArcLengthPath, free: FreeSpace, check_spacing_m: float = 0.002
               ) -> PathCheck:
    """Verify a smooth path: containment in the free space, clearance and curvature.

    Containment and clearance are checked on samples every ``check_spacing_m``; the
    curvature on samples 4x denser, refined at its peaks (:func:`max_curvature`).
    """
    n = max(16, int(math.ceil(path.length_m / check_spacing_m)) + 1)
    s = np.linspace(0.0, path.length_m, n)
    pts = path.evaluate(s)[0]
    region = free.region  # computed and prepared once per free space
    shapely.prepare(region)
    line = LineString(pts) if path.length_m > 0 else shapely.points(pts[0])
    inside = bool(region.covers(line))
    points = shapely.points(pts)
    # signed: negative for samples outside the free space (depth of the violation)
    signed = free.distance_to_boundary(pts) * np.where(shapely.covers(region, points),
                                                       1.0, -1.0)
    clearance = float(np.min(signed))
    if not inside:
        clearance = min(clearance, 0.0)
    kappa = max_curvature(path, check_spacing_m / 4)
    return PathCheck(inside, clearance, kappa, float(path.length_m))


def cubic_spline(points: np.ndarray, start_heading_rad: float | None = None,
                 spacing_m: float = 0.005) -> ArcLengthPath:
    """The paper's cubic spline through the polyline's corners (arc-length parameterised)."""
    return ArcLengthPath.through_waypoints(points, spacing_m, start_heading_rad)


def _left(v: np.ndarray) -> np.ndarray:
    return np.array([-v[1], v[0]])


@dataclass(frozen=True)
class _Piece:
    """A line (radius 0) or arc of the fillet path."""

    start: np.ndarray
    direction: np.ndarray  # unit tangent at start
    length: float
    signed_curvature: float

    def at(self, s: np.ndarray) -> np.ndarray:
        if self.signed_curvature == 0.0:
            return self.start + s[:, None] * self.direction
        k = self.signed_curvature
        ang = k * s
        left = _left(self.direction)
        return (self.start + (np.sin(ang) / k)[:, None] * self.direction
                + ((1.0 - np.cos(ang)) / k)[:, None] * left)


def _lead_in(start: np.ndarray, heading: float, target: np.ndarray, radius: float,
             reverse_turn: bool = False) -> tuple[list[_Piece], np.ndarray] | None:
    """Arc from ``start`` tangent to ``heading`` until the tangent points at ``target``.

    The arc turns towards the target, or away from it (the long way round) with
    ``reverse_turn``.
    """
    h = np.array([math.cos(heading), math.sin(heading)])
    to = target - start
    cross = h[0] * to[1] - h[1] * to[0]
    if cross == 0.0 and h @ to > 0:
        return [], start
    sigma = 1.0 if cross >= 0 else -1.0
    if reverse_turn:
        sigma = -sigma
    centre = start + sigma * radius * _left(h)
    D = target - centre
    dist = float(np.hypot(*D))
    if dist <= radius:
        return None
    lam = math.sqrt(dist * dist - radius * radius)
    theta = math.atan2(D[1], D[0]) - math.atan2(-sigma * radius, lam)
    t = np.array([math.cos(theta), math.sin(theta)])
    tangent_point = centre - sigma * radius * _left(t)
    a0 = math.atan2(*(start - centre)[::-1])
    a1 = math.atan2(*(tangent_point - centre)[::-1])
    sweep = (sigma * (a1 - a0)) % (2 * math.pi)
    return [_Piece(start, h, radius * sweep, sigma / radius)], tangent_point


def _aim_lead_in(poly: np.ndarray, heading: float, radius: float,
                 replan_from: Callable[[tuple[float, float]], np.ndarray | None],
                 reverse_turn: bool = False, iterations: int = 4) -> np.ndarray:
    """Re-plan from the end of the lead-in arc until the arc aims at the first corner.

    The lead-in arc leaves the start along ``heading`` and ends where its tangent
    points at the polyline's first corner; the rest of the path is re-planned from
    that point, which may change the first corner, so the two are iterated.
    """
    for _ in range(iterations):
        lead = _lead_in(poly[0], heading, poly[1], radius, reverse_turn)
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


def _turns(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    seg = np.diff(pts, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    unit = seg / seg_len[:, None]
    turn = np.zeros(len(pts))
    cross = unit[:-1, 0] * unit[1:, 1] - unit[:-1, 1] * unit[1:, 0]
    turn[1:-1] = np.arctan2(cross, np.einsum("ij,ij->i", unit[:-1], unit[1:]))
    return seg_len, unit, turn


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
        seg_len, unit, turn = _turns(pts)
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
    """
    pts = clean_polyline(points)
    if len(pts) < 2:
        raise GeometryError("smoothing: the path has fewer than 2 distinct points")
    pieces: list[_Piece] = []
    if start_heading_rad is not None:
        lead = _lead_in(pts[0], start_heading_rad, pts[1], lead_in_radius_m, reverse_turn)
        if lead is None:
            raise GeometryError("smoothing: lead-in arc does not fit before the first corner")
        pieces, new_start = lead
        pts = clean_polyline(np.vstack([new_start, pts[1:]]))
    pts, slack = _merge_chains(pts, min_radius_m)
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
        allowed = _DEVIATION_USE * max_deviation_m + slack[i]
        r_dev = allowed / sec_m1 if sec_m1 > 0 else math.inf
        share_in = seg_len[i - 1] * (1.0 if i == 1 else 0.5)
        share_out = seg_len[i] * (1.0 if i == k - 2 else 0.5)
        r_fit = min(share_in, share_out) / tan_half[i] if tan_half[i] > 0 else math.inf
        radius[i] = min(r_dev, r_fit)
        if not math.isfinite(radius[i]):
            radius[i] = 0.0
    cursor = pts[0]
    for i in range(1, k):
        t_in = radius[i] * tan_half[i] if i < k - 1 else 0.0
        end_line = pts[i] - t_in * unit[i - 1]
        length = float(np.hypot(*(end_line - cursor)))
        if length > 0:
            pieces.append(_Piece(cursor, unit[i - 1], length, 0.0))
        cursor = end_line
        if i < k - 1 and radius[i] > 0 and turn[i] != 0:
            sigma = math.copysign(1.0, turn[i])
            pieces.append(_Piece(cursor, unit[i - 1], radius[i] * abs(turn[i]),
                                 sigma / radius[i]))
            cursor = pts[i] + t_in * unit[i]
    return _pieces_path(pieces, pts[-1], spacing_m)


def _end_direction(piece: _Piece) -> np.ndarray:
    ang = piece.signed_curvature * piece.length
    c, s = math.cos(ang), math.sin(ang)
    d = piece.direction
    return np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])


def _angle(v: np.ndarray) -> float:
    return math.atan2(float(v[1]), float(v[0]))


def _corner_groups(pts: np.ndarray, radius_m: float) -> list[tuple[int, int, float]]:
    """Runs of interior vertices rounded by one circle: ``(first, last, sign)``.

    Consecutive same-direction corners are grouped while they are closer than
    ``radius_m`` or a circle of that radius cannot round them separately (the tangent
    lengths overlap on the segment between); the chain of vertices a grown obstacle
    corner has becomes one group.
    Collinear (zero-turn) vertices are skipped.
    """
    seg_len, _unit, turn = _turns(pts)
    groups: list[list] = []
    for i in range(1, len(pts) - 1):
        if turn[i] == 0.0:
            continue
        sign = math.copysign(1.0, turn[i])
        if groups and groups[-1][2] == sign and groups[-1][1] == i - 1:
            last = groups[-1]
            need = radius_m * (math.tan(min(abs(last[3]), 3.0) / 2)
                               + math.tan(min(abs(turn[i]), 3.0) / 2))
            if max(need, radius_m) > seg_len[i - 1]:
                last[1], last[3] = i, last[3] + turn[i]
                continue
        groups.append([i, i, sign, turn[i]])
    return [(g[0], g[1], g[2]) for g in groups]


class _BackwardArcError(Exception):
    """A corner circle would be travelled backwards: the neighbouring arcs clear it."""

    def __init__(self, index: int) -> None:
        super().__init__(index)
        self.index = index


def _tangent_chain(start: np.ndarray, goal: np.ndarray, centres: np.ndarray,
                   signs: np.ndarray, turns: np.ndarray, radius_m: float,
                   lead_in: tuple[float, float] | None = None,
                   lead_out: tuple[float, float] | None = None
                   ) -> tuple[float, list[_Piece]] | None:
    """Lines tangent to consecutive circles and arcs on them, from ``start`` to ``goal``.

    Circle ``j`` (centre ``centres[j]``, radius ``radius_m``) is travelled
    counter-clockwise for ``signs[j] = +1`` and clockwise for ``-1``; its arc must turn
    by about ``turns[j]`` (the polyline's turn there, within 90 degrees), else the
    construction is rejected (``None``; :class:`_BackwardArcError` when the arc would turn
    backwards a little). With ``lead_in = (heading_rad, sign)`` the path
    starts along that heading on the circle of ``radius_m`` tangent there, on the left
    (``sign = +1``) or right, and leaves it along the tangent to the next circle; with
    ``lead_out`` it likewise arrives at the goal along a heading on such a circle.
    """
    m = len(centres)
    # nodes: (centre, signed radius); a point is a circle of radius 0
    nodes: list[tuple[np.ndarray, float]] = []
    if lead_in is not None:
        h_in = np.array([math.cos(lead_in[0]), math.sin(lead_in[0])])
        nodes.append((start + lead_in[1] * radius_m * _left(h_in), lead_in[1] * radius_m))
    else:
        nodes.append((start, 0.0))
    nodes += [(centres[j], signs[j] * radius_m) for j in range(m)]
    if lead_out is not None:
        h_out = np.array([math.cos(lead_out[0]), math.sin(lead_out[0])])
        nodes.append((goal + lead_out[1] * radius_m * _left(h_out), lead_out[1] * radius_m))
    else:
        nodes.append((goal, 0.0))
    dirs: list[float] = []  # direction of line j, from node j to node j + 1
    lam: list[float] = []
    for (ca, ra), (cb, rb) in zip(nodes[:-1], nodes[1:], strict=True):
        v = cb - ca
        off = rb - ra
        d2 = float(v @ v) - off * off
        if d2 <= 0.0:
            return None
        ln = math.sqrt(d2)
        dirs.append(_angle(v) - math.atan2(off, ln))
        lam.append(ln)
    units = [np.array([math.cos(t), math.sin(t)]) for t in dirs]
    pieces: list[_Piece] = []
    if lead_in is not None:
        sweep = (lead_in[1] * (dirs[0] - lead_in[0])) % (2 * math.pi)
        pieces.append(_Piece(start, h_in, radius_m * sweep, lead_in[1] / radius_m))
    for j, ((ca, ra), d) in enumerate(zip(nodes[:-1], units, strict=True)):
        if 1 <= j <= m:  # node j is corner circle j - 1: its arc, then line j
            k = j - 1
            sweep = (signs[k] * (dirs[j] - dirs[j - 1])) % (2 * math.pi)
            if abs(sweep - abs(turns[k])) > math.pi / 2:
                if sweep > 1.5 * math.pi:
                    raise _BackwardArcError(k)
                return None
            q = ca - ra * _left(units[j - 1])
            pieces.append(_Piece(q, units[j - 1], radius_m * sweep, signs[k] / radius_m))
        pieces.append(_Piece(ca - ra * _left(d), d, lam[j], 0.0))
    if lead_out is not None:
        cb, rb = nodes[-1]
        sweep = (lead_out[1] * (lead_out[0] - dirs[-1])) % (2 * math.pi)
        pieces.append(_Piece(cb - rb * _left(units[-1]), units[-1], radius_m * sweep,
                             lead_out[1] / radius_m))
    return float(sum(p.length for p in pieces)), pieces


def _pieces_path(pieces: list[_Piece], goal: np.ndarray, spacing_m: float) -> ArcLengthPath:
    """Sample lines and arcs at uniform arc length and fit the quintic path."""
    pieces = [p for p in pieces if p.length > 0.0] or pieces[:1]
    lengths = np.array([p.length for p in pieces])
    total = float(lengths.sum())
    n = max(8, int(math.ceil(total / spacing_m)) + 1)
    s = np.linspace(0.0, total, n)
    edges = np.concatenate([[0.0], np.cumsum(lengths)])
    which = np.clip(np.searchsorted(edges, s, side="right") - 1, 0, len(pieces) - 1)
    out = np.empty((n, 2))
    for j, piece in enumerate(pieces):
        sel = which == j
        if np.any(sel):
            out[sel] = piece.at(np.clip(s[sel] - edges[j], 0.0, piece.length))
    out[-1] = goal  # end exactly at the goal
    first, last = pieces[0], pieces[-1]
    ends = (first.direction, first.signed_curvature * _left(first.direction),
            _end_direction(last), last.signed_curvature * _left(_end_direction(last)))
    return ArcLengthPath(s, out, end_derivatives=ends)


def tangent_circle_path(points: np.ndarray, radius_m: float, spacing_m: float = 0.005,
                        inset_m: float = 1e-4, start_heading_rad: float | None = None
                        ) -> ArcLengthPath | None:
    """Round each corner group with a circle that *contains* its corners.

    A fillet tangent to both legs of a corner cuts inside it; on a shortest path every
    corner touches an obstacle, so such a fillet enters it. Here each run of corners
    (:func:`_corner_groups`) gets a circle of ``radius_m`` whose disk contains the
    run's vertices -- the path goes round the outside of the corner -- and the path is
    the chain of lines tangent to consecutive circles (and from the start, to the goal)
    with arcs on the circles. The circle centres are placed to minimise the length
    (SLSQP) subject to the containment constraints, so only the corners that need room
    move the path, and only by what they need.

    Parameters
    ----------
    points : numpy.ndarray
        ``(k, 2)`` polyline [m] (a shortest path; free end heading).
    radius_m : float
        Radius of every arc [m].
    spacing_m : float
        Arc-length spacing of the samples fitted by the quintic spline [m].
    inset_m : float
        The vertices are kept at least this far inside the circles [m], for the
        quintic fit's small departures from the arcs.
    start_heading_rad : float, optional
        Heading at the start [rad]: the path begins with an arc of ``radius_m`` tangent
        to it (turning left or right, whichever gives the shorter path).

    Returns
    -------
    ArcLengthPath or None
        ``None`` when the construction does not exist (a start or goal inside a
        circle, opposite turns too close for the S-bend, or the optimiser fails). The
        path is *not* verified here; see :func:`check_path`.
    """
    pts = clean_polyline(points)
    if len(pts) < 2 or (len(pts) < 3 and start_heading_rad is None):
        return None
    groups = _corner_groups(pts, radius_m) if len(pts) > 2 else []
    if not groups and start_heading_rad is None:
        return None
    _seg_len, unit, turn = _turns(pts)
    while True:
        # a corner whose circle would be travelled backwards is dropped and the rest
        # re-solved (the verification still checks the path against the obstacles)
        best, backward = _solve_circles(pts, groups, unit, turn, radius_m, inset_m,
                                        start_heading_rad)
        if best is None and backward is not None and len(groups) > 1:
            del groups[backward]
            continue
        break
    if best is None:
        return None
    return _pieces_path(best[1], pts[-1], spacing_m)


def _solve_circles(pts: np.ndarray, groups: list[tuple[int, int, float]], unit: np.ndarray,
                   turn: np.ndarray, radius_m: float, inset_m: float,
                   start_heading_rad: float | None
                   ) -> tuple[tuple[float, list[_Piece]] | None, int | None]:
    """Place the circles of :func:`tangent_circle_path`; also the first backward arc."""
    from scipy.optimize import minimize

    signs = np.array([g[2] for g in groups])
    turns = np.array([float(np.sum(turn[a:b + 1])) for a, b, _ in groups])
    members = [pts[a:b + 1] for a, b, _ in groups]
    centres0 = []
    for (a, b, sign), mem in zip(groups, members, strict=True):
        bis = _left(unit[a - 1]) + _left(unit[b])
        bis = sign * bis / max(float(np.hypot(*bis)), 1e-12)
        mid = mem.mean(axis=0)
        spread = float(np.max(np.hypot(*(mem - mid).T)))
        if spread >= radius_m - inset_m:
            return None, None
        centres0.append(mid + (radius_m - inset_m - spread) * bis)
    start, goal = pts[0], pts[-1]
    owner = np.concatenate([[j] * len(g) for j, g in enumerate(members)]).astype(int) \
        if members else np.zeros(0, dtype=int)
    stacked = np.vstack(members) if members else np.zeros((0, 2))
    m = len(groups)

    def decode(x: np.ndarray, attach: tuple[bool, bool]) -> np.ndarray:
        # attach[0]: circle 0 passes through the start (x[0] is the start's angle on it);
        # attach[1]: the last circle passes through the goal (x[-1] likewise)
        lo = 1 if attach[0] else 0
        hi = len(x) - (1 if attach[1] else 0)
        parts = []
        if attach[0]:
            parts.append(start - radius_m * np.array([math.cos(x[0]), math.sin(x[0])]))
        parts += list(x[lo:hi].reshape(-1, 2))
        if attach[1]:
            parts.append(goal - radius_m * np.array([math.cos(x[-1]), math.sin(x[-1])]))
        return np.array(parts).reshape(-1, 2)

    def chain(x: np.ndarray, attach: tuple[bool, bool], lead: tuple[float, float] | None
              ) -> tuple[float, list[_Piece]] | None:
        cs = decode(x, attach)
        lead_in, lead_out = lead, None
        lo, hi = 0, m
        if attach[0]:  # the path starts on circle 0, tangent to it at the start
            lead_in = (float(x[0]) + signs[0] * math.pi / 2, float(signs[0]))
            lo = 1
        if attach[1]:
            lead_out = (float(x[-1]) + signs[-1] * math.pi / 2, float(signs[-1]))
            hi = m - 1
        try:
            return _tangent_chain(start, goal, cs[lo:hi], signs[lo:hi], turns[lo:hi],
                                  radius_m, lead_in, lead_out)
        except _BackwardArcError as err:
            raise _BackwardArcError(err.index + lo) from None

    def containment(x: np.ndarray, attach: tuple[bool, bool]) -> np.ndarray:
        c = decode(x, attach)[owner]
        return (radius_m - inset_m) ** 2 - np.sum((c - stacked) ** 2, axis=1)

    def initial(attach: tuple[bool, bool]) -> np.ndarray:
        x = [np.asarray(c) for c in centres0]
        if attach[0]:
            x[0] = np.array([_angle(start - centres0[0])])
        if attach[1]:
            x[-1] = np.array([_angle(goal - centres0[-1])])
        return np.concatenate(x) if x else np.zeros(0)

    def length(x: np.ndarray, attach: tuple[bool, bool],
               lead: tuple[float, float] | None) -> float:
        try:
            res = chain(x, attach, lead)
        except _BackwardArcError:
            return 1e6
        return 1e6 if res is None else res[0]

    leads: list[tuple[float, float] | None] = [None]
    if start_heading_rad is not None:
        leads = [(start_heading_rad, 1.0), (start_heading_rad, -1.0)]
    modes = [(False, False)]
    if start_heading_rad is None and m > 0:
        # a start or goal too close to its corner lies inside the circle: put it on it
        modes += [(True, False), (False, True)] + ([(True, True)] if m > 1 else [])
    best: tuple[float, list[_Piece]] | None = None
    backward: int | None = None
    for attach in modes:
        for lead in leads:
            x0 = initial(attach)
            try:
                if chain(x0, attach, lead) is None:
                    continue
            except _BackwardArcError as err:
                backward = err.index if backward is None else backward
                continue
            x = x0
            if len(x0):
                try:
                    res = minimize(length, x0, args=(attach, lead), method="SLSQP",
                                   constraints=[{"type": "ineq", "fun": containment,
                                                 "args": (attach,)}],
                                   options={"maxiter": 200, "ftol": 1e-12})
                    if length(res.x, attach, lead) < length(x0, attach, lead):
                        x = res.x
                except (ValueError, FloatingPointError):  # pragma: no cover
                    x = x0
            if not np.all(containment(x, attach) >= -1e-12):
                continue
            try:
                found = chain(x, attach, lead)
            except _BackwardArcError:
                found = None
            if found is not None and (best is None or found[0] < best[0]):
                best = found
        if best is not None:
            break  # the attached modes are only for when the plain one fails
    return best, backward


def smooth(polyline: np.ndarray, free: FreeSpace,
           replan: Callable[[float, tuple[float, float]], np.ndarray | None] | None = None,
           start_heading_rad: float | None = None, max_curvature_per_m: float = 10.0,
           margins_m: tuple[float, ...] | None = None,
           max_length_ratio: float = 1.01) -> SmoothedPath:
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
        without it only the cubic spline is tried.
    start_heading_rad : float, optional
        Heading at the start [rad].
    max_curvature_per_m : float
        Curvature bound [1/m].
    margins_m : tuple of float, optional
        Margins to try, in order; by default derived from the sharpest corner so that
        fillets of radius ``1 / max_curvature_per_m`` fit, then larger and smaller ones.
    max_length_ratio : float
        Target on the smoothed length relative to the given polyline.

    Returns
    -------
    SmoothedPath
        The cubic spline or the tangent-circle repair if collision-free, within the
        curvature bound and within a tenth of the allowed excess length; else the
        shortest of the candidates tried until the first margin re-plan within all
        bounds; otherwise the best collision-free candidate (within both bounds before
        within one, then the shortest).

    Raises
    ------
    GeometryError
        If no candidate is collision-free.
    """
    pts = clean_polyline(polyline)
    if len(pts) < 2:
        raise GeometryError("smoothing: the path has fewer than 2 distinct points")
    start = (float(pts[0][0]), float(pts[0][1]))
    min_radius = _RADIUS_FACTOR / max_curvature_per_m
    poly_length = float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))
    max_length = max_length_ratio * poly_length
    # a local repair this close to the polyline is taken without trying the re-plans
    near_length = (1.0 + _NEAR_FRACTION * (max_length_ratio - 1.0)) * poly_length
    candidates: list[SmoothedPath] = []

    def score(c: SmoothedPath) -> tuple[bool, bool, float]:
        k_ok = c.check.max_curvature_per_m <= max_curvature_per_m
        l_ok = c.check.length_m <= max_length
        return (not (k_ok and l_ok), not k_ok, c.check.length_m)

    def consider(path: ArcLengthPath, method: str, margin: float,
                 poly: np.ndarray) -> SmoothedPath | None:
        cand = SmoothedPath(path, method, check_path(path, free), margin, poly)
        logger.debug("smoothing %s margin %.4g: free=%s kappa=%.3g length=%.4f", method,
                     margin, cand.check.collision_free, cand.check.max_curvature_per_m,
                     cand.check.length_m)
        if cand.check.collision_free:
            candidates.append(cand)
            if not score(cand)[0]:
                return cand
        return None

    done = consider(cubic_spline(pts, start_heading_rad), "cubic", 0.0, pts)
    if done:
        return done
    # local repair first: each corner group is rounded from outside, nothing else moves
    for factor in _CIRCLE_RADIUS_FACTORS:
        path = tangent_circle_path(pts, factor / max_curvature_per_m,
                                   start_heading_rad=start_heading_rad)
        if path is None:
            continue
        if factor != _CIRCLE_RADIUS_FACTORS[-1] and max_curvature(path) > max_curvature_per_m:
            continue  # the fit overshoots the bound: a larger radius next (cheap test first)
        done = consider(path, "circles", 0.0, pts)
        if done and done.check.length_m <= near_length:
            return done
        if done:
            break  # within the targets but not near the polyline: try the re-plans too
    if margins_m is None:
        seg = np.diff(pts, axis=0)
        ang = np.abs(np.diff(np.unwrap(np.arctan2(seg[:, 1], seg[:, 0])))) if len(seg) > 1 \
            else np.zeros(1)
        th = float(min(np.max(ang, initial=0.0), math.radians(120)))
        base = max(min_radius * (1.0 / math.cos(th / 2) - 1.0) / _DEVIATION_USE, 1e-4)
        # rounded up to 1e-4 m times a power of two, so graphs per margin can be reused
        base = 1e-4 * 2.0 ** math.ceil(math.log2(base / 1e-4))
        margins_m = (base, 2 * base, 4 * base, base / 4, base / 16, 8 * base, 16 * base)
    for margin in margins_m:
        first = replan(margin, start) if replan is not None else None
        if first is None:
            continue
        options = [(min_radius, False)]
        if start_heading_rad is not None:
            options = [(r, rev) for r in (min_radius, min_radius / 2, min_radius / 8)
                       for rev in (False, True)]
        for lead, reverse in options:
            poly = first
            if start_heading_rad is not None and replan is not None:
                poly = _aim_lead_in(first, start_heading_rad, lead,
                                    lambda p, m=margin: replan(m, p), reverse)
            for merge_radius in (min_radius, 0.0):  # with and without merged chains
                try:
                    path = fillet_path(poly, margin, start_heading_rad, lead,
                                       reverse_turn=reverse, min_radius_m=merge_radius)
                except GeometryError:
                    continue
                done = consider(path, "fillet", margin, clean_polyline(poly))
                if done:
                    return min(candidates, key=score)
    if candidates:
        return min(candidates, key=score)
    raise GeometryError("smoothing: no collision-free smooth path found (the passage may be "
                        "exactly as wide as the robot); try a smaller robot_radius_m or "
                        "clearance_m")
