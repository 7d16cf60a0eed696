"""Smoothing of the shortest polyline into a curvature-bounded path that stays in free space.

The paper's smoother is a cubic spline through the polyline's corners. Every corner
of a shortest path touches an obstacle, so such a spline usually cuts into one; it is
kept as the default and *verified*, and when it leaves the free space (or bends more
than the curvature bound) the path is *repaired*:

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
        ``"cubic"`` (the paper's spline passed verification) or ``"fillet"`` (repaired).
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

    @property
    def acceptable(self) -> bool:
        """Collision-free (the curvature bound is checked separately)."""
        return self.check.collision_free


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


def check_path(path: ArcLengthPath, free: FreeSpace, check_spacing_m: float = 0.002
               ) -> PathCheck:
    """Verify a smooth path: containment in the free space, clearance and curvature."""
    n = max(16, int(math.ceil(path.length_m / check_spacing_m)) + 1)
    s = np.linspace(0.0, path.length_m, n)
    d = path.evaluate(s)
    pts, d1, d2 = d[0], d[1], d[2]
    speed = np.hypot(d1[:, 0], d1[:, 1])
    curv = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.maximum(speed, 1e-12) ** 3
    region = free.region
    shapely.prepare(region)
    line = LineString(pts) if path.length_m > 0 else shapely.points(pts[0])
    inside = bool(region.covers(line))
    boundary = region.boundary
    shapely.prepare(boundary)
    points = shapely.points(pts)
    # signed: negative for samples outside the free space (depth of the violation)
    signed = shapely.distance(boundary, points) * np.where(shapely.covers(region, points),
                                                           1.0, -1.0)
    clearance = float(np.min(signed))
    if not inside:
        clearance = min(clearance, 0.0)
    return PathCheck(inside, clearance, float(np.max(curv)), float(path.length_m))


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
    out[-1] = pts[-1]  # end exactly at the goal
    first, last = pieces[0], pieces[-1]
    ends = (first.direction, first.signed_curvature * _left(first.direction),
            _end_direction(last), last.signed_curvature * _left(_end_direction(last)))
    return ArcLengthPath(s, out, end_derivatives=ends)


def _end_direction(piece: _Piece) -> np.ndarray:
    ang = piece.signed_curvature * piece.length
    c, s = math.cos(ang), math.sin(ang)
    d = piece.direction
    return np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])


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
        The first candidate that is collision-free, within the curvature bound and
        within ``max_length_ratio``; otherwise the best collision-free candidate
        (within both bounds before within one, then the shortest).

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
    max_length = max_length_ratio * float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))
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
                    return done
    if candidates:
        return min(candidates, key=score)
    raise GeometryError("smoothing: no collision-free smooth path found (the passage may be "
                        "exactly as wide as the robot); try a smaller robot_radius_m or "
                        "clearance_m")
