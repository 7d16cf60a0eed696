"""Tangent-circle repair: round each run of corners from outside with a circle.

A fillet tangent to both legs of a corner cuts inside it; on a shortest path every
corner touches an obstacle, so such a fillet enters it. Here each run of corners
(:func:`_corner_groups`) is rounded by a circle whose disk *contains* the run's
vertices (the path goes round the outside of the obstacle corner), the path being the
chain of lines tangent to consecutive circles (:func:`_tangent_chain`); the centres
are placed by SLSQP to minimise the length (:func:`_solve_circles`), on its exact
gradient (:mod:`~wmr_opt.planning.smoothing.chain_gradient`). Only the corners
that need room move the path, so it stays within a fraction of a percent of the
polyline's length. With a start heading, :func:`replanned_lead_in_path` re-plans the
corners from where the lead-in turn ends.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from wmr_opt.planning.smoothing.budget import MeteredRun, WorkBudget
from wmr_opt.planning.smoothing.chain_batch import BatchLengths
from wmr_opt.planning.smoothing.chain_gradient import LengthGradient
from wmr_opt.planning.smoothing.chain_length import chain_length, settle, with_short_lead
from wmr_opt.planning.smoothing.constants import TUNING
from wmr_opt.planning.smoothing.corners import (
    _BackwardArcError,
    _chain_length,
    _lead_too_short,
    corner_geometry,
    full_turn,
    sequential_sum,
)
from wmr_opt.planning.smoothing.pieces import (
    HalfTurn,
    Piece,
    left_normal,
    pieces_path,
    turn_pieces,
)
from wmr_opt.planning.smoothing.spline import clean_polyline, polyline_turns
from wmr_opt.trajectory import ArcLengthPath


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
    seg_len, _unit, turn = polyline_turns(pts)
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


def _tangent_chain(start: np.ndarray, goal: np.ndarray, centres: np.ndarray,
                   signs: np.ndarray, turns: np.ndarray, radius_m: float,
                   lead_in: tuple[float, float] | None = None,
                   lead_out: tuple[float, float] | None = None,
                   rate_per_m2: float = math.inf, iterations: int = TUNING.chain_iterations,
                   length_only: bool = False) -> tuple[float, list[Piece]] | None:
    """The tangent chain of :func:`_fixed_chain`; a short lead-in turn if it has none.

    See :func:`~.chain_length.with_short_lead` (the same two passes as the length's).
    """
    return with_short_lead(
        lambda adapt: _fixed_chain(start, goal, centres, signs, turns, radius_m, lead_in,
                                   lead_out, rate_per_m2, iterations, length_only, adapt),
        lead_in is not None and iterations != 0 and math.isfinite(rate_per_m2))


def _fixed_chain(start: np.ndarray, goal: np.ndarray, centres: np.ndarray,
                 signs: np.ndarray, turns: np.ndarray, radius_m: float,
                 lead_in: tuple[float, float] | None = None,
                 lead_out: tuple[float, float] | None = None,
                 rate_per_m2: float = math.inf, iterations: int = TUNING.chain_iterations,
                 length_only: bool = False, adapt_lead: bool = False
                 ) -> tuple[float, list[Piece]] | None:
    """Lines tangent to consecutive circles and turns on them, from ``start`` to ``goal``.

    Circle ``j`` (centre ``centres[j]``, radius ``radius_m``) is travelled
    counter-clockwise for ``signs[j] = +1`` and clockwise for ``-1``; its turn must be
    about ``turns[j]`` (the polyline's turn there, within 90 degrees), else the
    construction is rejected (``None``; :class:`_BackwardArcError` when the arc would turn
    backwards a little). With ``lead_in = (heading_rad, sign)`` the path
    starts along that heading on the circle of ``radius_m`` tangent there, on the left
    (``sign = +1``) or right, and leaves it along the tangent to the next circle; with
    ``lead_out`` it likewise arrives at the goal along a heading on such a circle.

    With a finite ``rate_per_m2`` every line joins a turn through a clothoid of that
    ``|d kappa / ds|`` (:func:`corner_geometry`): the path stays outside every circle's
    disk, the lines being tangent to slightly larger concentric circles whose radius
    depends on the turn (small turns are two clothoids), so the directions are found by
    fixed-point iteration. ``None`` also when a lead turn is smaller than its clothoid,
    a line shorter than the clothoids' offsets, or the iteration does not converge.
    With ``length_only`` the pieces are not built (an empty list); with
    ``iterations=0`` as well, every turn has full clothoids (a small turn's arc length
    counted as 0): the smooth proxy of the length the optimiser minimises.

    The lines and turns are those of :func:`~.chain_length.settle`, the one definition
    of the chain its length is also computed from.
    """
    st = settle((float(start[0]), float(start[1])), (float(goal[0]), float(goal[1])),
                np.asarray(centres, dtype=float).tolist(), np.asarray(signs).tolist(),
                np.asarray(turns).tolist(), radius_m, lead_in, lead_out, rate_per_m2,
                iterations, adapt_lead)
    if st is None:
        return None
    full = full_turn(radius_m, rate_per_m2)
    # the corners' clothoids of the settled sweeps (the proxy's: the full turns)
    geo = [(full, full.y_centre, full.x_centre)] * len(st.sweeps) if iterations == 0 \
        else [corner_geometry(radius_m, rate_per_m2, sw, full) for sw in st.sweeps]
    if length_only:
        total = _chain_length(lead_in, lead_out, st.dirs, st.lam, st.sweeps, geo, full,
                              st.lead_half)
        return None if total is None else (total, [])
    nodes = [(np.array([x, y]), r) for x, y, r in st.nodes]
    h_in = None if st.h_in is None else np.array(st.h_in)
    return _chain_pieces(start, h_in, nodes, st.dirs, st.lam, st.sweeps, geo, signs, full,
                         lead_out, st.lead_half)


def _chain_pieces(start: np.ndarray, h_in: np.ndarray | None,
                  nodes: list[tuple[np.ndarray, float]], dirs: list[float], lam: list[float],
                  sweeps: list[float], geo: list[tuple[HalfTurn, float, float]],
                  signs: np.ndarray, full: HalfTurn, lead_out: tuple[float, float] | None,
                  lead_half: HalfTurn | None = None) -> tuple[float, list[Piece]] | None:
    """The pieces of a converged tangent chain (see :func:`_tangent_chain`).

    ``lead_half`` is the lead-in's clothoid (default ``full``).
    """
    lead_half = lead_half or full
    units = [np.array([math.cos(t), math.sin(t)]) for t in dirs]
    pieces: list[Piece] = []
    m = len(geo)
    offsets = ([lead_half.x_centre] if h_in is not None else [0.0]) + [g[2] for g in geo]
    if h_in is not None:
        sign = math.copysign(1.0, nodes[0][1])
        sweep = (sign * (dirs[0] - math.atan2(h_in[1], h_in[0]))) % (2 * math.pi)
        if _lead_too_short(sweep, lead_half, full):
            return None
        pieces += turn_pieces(start, h_in, sign, lead_half, max(sweep, lead_half.turn),
                              lead_in=False)
    for j, ((ca, ra), d) in enumerate(zip(nodes[:-1], units, strict=True)):
        if 1 <= j <= m:  # node j is corner circle j - 1: its turn, then line j
            k = j - 1
            q = ca - ra * left_normal(units[j - 1]) - geo[k][2] * units[j - 1]
            pieces += turn_pieces(q, units[j - 1], signs[k], geo[k][0], sweeps[k])
        line_start = ca - ra * left_normal(d) + offsets[j] * d
        pieces.append(Piece(line_start, d, lam[j], 0.0))
    if lead_out is not None:
        cb, rb = nodes[-1]
        sweep = (lead_out[1] * (lead_out[0] - dirs[-1])) % (2 * math.pi)
        if sweep < full.turn:
            return None
        q = cb - rb * left_normal(units[-1]) - full.x_centre * units[-1]
        pieces += turn_pieces(q, units[-1], lead_out[1], full, sweep, lead_out=False)
    return sequential_sum([p.length for p in pieces]), pieces


def tangent_circle_path(points: np.ndarray, radius_m: float, spacing_m: float = 0.005,
                        inset_m: float = 1e-4, start_heading_rad: float | None = None,
                        max_curvature_rate_per_m2: float = TUNING.default_max_curvature_rate_per_m2,
                        budget: WorkBudget | None = None) -> ArcLengthPath | None:
    """Round each corner group with a circle that *contains* its corners.

    A fillet tangent to both legs of a corner cuts inside it; on a shortest path every
    corner touches an obstacle, so such a fillet enters it. Here each run of corners
    (:func:`_corner_groups`) gets a circle of ``radius_m`` whose disk contains the
    run's vertices -- the path goes round the outside of the corner -- and the path is
    the chain of lines tangent to consecutive circles (and from the start, to the goal)
    with arcs on the circles. The circle centres are placed to minimise the length
    (SLSQP) subject to the containment constraints, so only the corners that need room
    move the path, and only by what they need. Lines join arcs through clothoids of
    ``|d kappa / ds| = max_curvature_rate_per_m2`` (curvature-continuous; the lines are
    then tangent to slightly larger concentric circles, see :func:`_tangent_chain`).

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
        to it (turning left or right, whichever gives the shorter path); a turn
        smaller than its clothoid's is one clothoid from a lower start curvature.
    max_curvature_rate_per_m2 : float
        ``|d kappa / ds|`` of the clothoids [1/m^2]; ``inf`` joins lines and arcs
        directly (a curvature step).
    budget : WorkBudget, optional
        The optimiser's work left in this query, shared with other calls (none: the
        iteration limits alone).

    Returns
    -------
    ArcLengthPath or None
        ``None`` when the construction does not exist (a start or goal inside a
        circle, opposite turns too close for the S-bend, or the optimiser fails). The
        path is *not* verified here; see :func:`~wmr_opt.planning.smoothing.check_path`.
    """
    pts = clean_polyline(points)
    if len(pts) < 2 or (len(pts) < 3 and start_heading_rad is None):
        return None
    best = _circle_chain(pts, radius_m, inset_m, start_heading_rad,
                         max_curvature_rate_per_m2, budget=budget)
    if best is None:
        return None
    return pieces_path(best[1], pts[-1], spacing_m)


def _circle_chain(pts: np.ndarray, radius_m: float, inset_m: float,
                  start_heading_rad: float | None, rate_per_m2: float,
                  origin: np.ndarray | None = None, budget: WorkBudget | None = None
                  ) -> _Chain | None:
    """The shortest tangent chain of a cleaned polyline (see :func:`tangent_circle_path`).

    With ``origin`` the path starts there (with its lead-in turn) instead of at
    ``pts[0]``, which is then only where the lead-in ends (the corners' turns are those
    of ``pts``).
    """
    groups = _corner_groups(pts, radius_m) if len(pts) > 2 else []
    if not groups and start_heading_rad is None:
        return None
    _seg_len, unit, turn = polyline_turns(pts)
    while True:
        # a corner whose circle would be travelled backwards is dropped and the rest
        # re-solved (the verification still checks the path against the obstacles)
        best, backward = _solve_circles(pts, groups, unit, turn, radius_m, inset_m,
                                        start_heading_rad, rate_per_m2, origin, budget)
        if best is None and backward is not None and len(groups) > 1:
            del groups[backward]
            continue
        return best


def _lead_end(pieces: list[Piece]) -> np.ndarray | None:
    """Where the first line of a chain starts (the end of its lead-in turn) [m]."""
    for piece in pieces:
        if piece.signed_curvature == 0.0 and piece.curvature_rate == 0.0:
            return piece.start
    return None


def replanned_lead_in_path(points: np.ndarray, radius_m: float, start_heading_rad: float,
                           replan_from: Callable[[tuple[float, float]], np.ndarray | None],
                           spacing_m: float = 0.005, inset_m: float = 1e-4,
                           max_curvature_rate_per_m2: float
                           = TUNING.default_max_curvature_rate_per_m2,
                           iterations: int = 6, budget: WorkBudget | None = None
                           ) -> tuple[ArcLengthPath, np.ndarray] | None:
    """A tangent-circle path whose corners are re-planned from the end of its lead-in.

    The lead-in turn from the start heading ends off the polyline's first leg, so the
    line after it sees the first obstacle from elsewhere and may cut a vertex the
    polyline from the start did not touch. Here the shortest polyline is re-planned
    from where the lead-in ends (``replan_from``), and the chain is rebuilt: the
    lead-in from the start, then circles round the re-planned polyline's corners (its
    turns measured from the lead-in's end); iterated until the re-planned corners no
    longer change. The path is *not* verified here.

    Parameters
    ----------
    points : numpy.ndarray
        ``(k, 2)`` shortest polyline from the start [m].
    radius_m : float
        Radius of every arc [m].
    start_heading_rad : float
        Heading at the start [rad].
    replan_from : callable
        ``replan_from((x, y))``: shortest polyline from that point to the goal [m], or
        ``None``.
    spacing_m : float
        Arc-length spacing of the samples fitted by the quintic spline [m].
    inset_m : float
        The vertices are kept at least this far inside the circles [m].
    max_curvature_rate_per_m2 : float
        ``|d kappa / ds|`` of the clothoids [1/m^2].
    iterations : int
        Most re-plans.
    budget : WorkBudget, optional
        The optimiser's work left in this query (see :func:`tangent_circle_path`).

    Returns
    -------
    tuple or None
        The path and the polyline it rounds (the start, then the re-planned corners
        and the goal) [m]; ``None`` when the corners do not settle or a chain does not
        exist.
    """
    pts = clean_polyline(points)
    if len(pts) < 2:
        return None
    origin = pts[0]
    rest = pts
    for _ in range(iterations):
        best = _circle_chain(rest, radius_m, inset_m, start_heading_rad,
                             max_curvature_rate_per_m2, origin, budget)
        end = None if best is None else _lead_end(best[1])
        if end is None:
            return None
        new = replan_from((float(end[0]), float(end[1])))
        if new is None or len(new) < 2:
            return None
        new = clean_polyline(new)
        if len(new) == len(rest) and np.allclose(new[1:], rest[1:], rtol=0.0, atol=1e-12):
            path = pieces_path(best[1], pts[-1], spacing_m)
            return path, clean_polyline(np.vstack([origin, rest[1:]]))
        rest = new
    return None


def _initial_centres(pts: np.ndarray, groups: list[tuple[int, int, float]], unit: np.ndarray,
                     radius_m: float, inset_m: float) -> list[np.ndarray] | None:
    """Starting centres: each group's circle pushed out along its corner bisector.

    The centre lies on the bisector of the group's incoming and outgoing legs, on the
    inside of the turn, as far from the vertices' mean as the disk of radius
    ``radius_m - inset_m`` allows while still containing all of them. ``None`` when a
    group's vertices spread too far for such a disk.
    """
    centres0 = []
    for a, b, sign in groups:
        mem = pts[a:b + 1]
        bis = left_normal(unit[a - 1]) + left_normal(unit[b])
        bis = sign * bis / max(float(np.hypot(*bis)), 1e-12)
        mid = mem.mean(axis=0)
        spread = float(np.max(np.hypot(*(mem - mid).T)))
        if spread >= radius_m - inset_m:
            return None
        centres0.append(mid + (radius_m - inset_m - spread) * bis)
    return centres0


_Attach = tuple[bool, bool]
_Lead = tuple[float, float] | None
_Chain = tuple[float, list[Piece]]


@dataclass(frozen=True)
class _CircleLayout:
    """The optimisation problem of :func:`_solve_circles` for fixed corner groups.

    The variables ``x`` are the circle centres, except that with ``attach[0]`` circle 0
    passes through the start (``x[0]`` is the start's angle on it) and with
    ``attach[1]`` the last circle passes through the goal (``x[-1]`` likewise).
    """

    start: np.ndarray
    goal: np.ndarray
    radius_m: float
    inset_m: float
    signs: np.ndarray  # +1 counter-clockwise, per group
    turns: np.ndarray  # the polyline's turn per group [rad]
    owner: np.ndarray  # group of each stacked vertex
    stacked: np.ndarray  # the groups' vertices, (n, 2) [m]
    centres0: list[np.ndarray]
    rate_per_m2: float = math.inf  # |d kappa / ds| of the clothoids (inf: none)

    @classmethod
    def of(cls, pts: np.ndarray, groups: list[tuple[int, int, float]], turn: np.ndarray,
           radius_m: float, inset_m: float, centres0: list[np.ndarray],
           rate_per_m2: float = math.inf) -> _CircleLayout:
        """The layout of ``groups`` on the polyline ``pts`` (per-vertex ``turn``)."""
        signs = np.array([g[2] for g in groups])
        turns = np.array([float(np.sum(turn[a:b + 1])) for a, b, _ in groups])
        members = [pts[a:b + 1] for a, b, _ in groups]
        owner = np.concatenate([[j] * len(g) for j, g in enumerate(members)]).astype(int) \
            if members else np.zeros(0, dtype=int)
        stacked = np.vstack(members) if members else np.zeros((0, 2))
        return cls(pts[0], pts[-1], radius_m, inset_m, signs, turns, owner, stacked,
                   centres0, rate_per_m2)

    @property
    def m(self) -> int:
        """Number of circles."""
        return len(self.centres0)

    def decode(self, x: np.ndarray, attach: _Attach) -> np.ndarray:
        """Circle centres ``(m, 2)`` [m] from the variables."""
        lo = 1 if attach[0] else 0
        hi = len(x) - (1 if attach[1] else 0)
        parts = []
        if attach[0]:
            parts.append(self.start - self.radius_m * np.array([math.cos(x[0]),
                                                                 math.sin(x[0])]))
        parts += list(x[lo:hi].reshape(-1, 2))
        if attach[1]:
            parts.append(self.goal - self.radius_m * np.array([math.cos(x[-1]),
                                                                math.sin(x[-1])]))
        return np.array(parts).reshape(-1, 2)

    def chain(self, x: np.ndarray, attach: _Attach, lead: _Lead,
              proxy: bool = False) -> _Chain | None:
        """Length and pieces of the tangent chain (see :func:`_tangent_chain`).

        With ``proxy`` only the length of the proxy chain (full clothoids everywhere).
        """
        cs = self.decode(x, attach)
        signs = self.signs
        lead_in, lead_out = lead, None
        lo, hi = 0, self.m
        if attach[0]:  # the path starts on circle 0, tangent to it at the start
            lead_in = (float(x[0]) + signs[0] * math.pi / 2, float(signs[0]))
            lo = 1
        if attach[1]:
            lead_out = (float(x[-1]) + signs[-1] * math.pi / 2, float(signs[-1]))
            hi = self.m - 1
        try:
            return _tangent_chain(self.start, self.goal, cs[lo:hi], signs[lo:hi],
                                  self.turns[lo:hi], self.radius_m, lead_in, lead_out,
                                  self.rate_per_m2, 0 if proxy else TUNING.chain_iterations,
                                  length_only=proxy)
        except _BackwardArcError as err:
            raise _BackwardArcError(err.index + lo) from None

    def containment(self, x: np.ndarray, attach: _Attach) -> np.ndarray:
        """Per vertex: ``(radius - inset)^2`` minus its squared distance to its centre."""
        c = self.decode(x, attach)[self.owner]
        return (self.radius_m - self.inset_m) ** 2 - np.sum((c - self.stacked) ** 2, axis=1)

    def restore(self, x: np.ndarray, attach: _Attach, steps: int = 4) -> np.ndarray:
        """``x`` moved the least to satisfy :meth:`containment` (Gauss-Newton).

        SLSQP's result at a loose ``ftol`` may violate the constraints by up to about
        ``ftol``; from there a run on the exact length balances the objective against
        the violation's penalty and its line search stalls (and the check
        ``containment >= -1e-12`` of a result rejects it). The constraints violated by
        more than ``TUNING.restored_m2`` are pushed to ``+TUNING.restored_m2`` by
        minimum-norm Newton steps on the exact :meth:`containment_jacobian`; ``x`` itself
        when none is violated or the steps do not make every constraint hold within
        ``TUNING.restore_step`` (a constraint nearly independent of the variables, e.g. of
        an attached circle's angle).
        """
        y = x
        for _ in range(steps):
            g = self.containment(y, attach)
            bad = g < -TUNING.restored_m2  # a rounding's violation (~1e-18) is left alone
            if not bad.any():
                return y
            jac = self.containment_jacobian(y, attach)[bad]
            y = y + np.linalg.lstsq(jac, TUNING.restored_m2 - g[bad], rcond=None)[0]
            if not np.max(np.abs(y - x)) <= TUNING.restore_step:
                break
        return y if np.all(self.containment(y, attach) >= -TUNING.restored_m2) \
            and np.max(np.abs(y - x), initial=0.0) <= TUNING.restore_step else x

    def cannot_attach(self, attach: _Attach) -> bool:
        """Whether no circle through an attached end can contain its group's vertices.

        A circle of radius ``r`` through the start (goal) has its centre ``r`` from
        it, so a vertex it contains within :meth:`containment`'s acceptance
        (``>= -1e-12``) is at most ``r + sqrt((r - inset)^2 + 1e-12)`` from that end
        (triangle inequality). A group with a vertex farther than that (with a
        rounding's slack) is infeasible whatever the angle: SLSQP would spend its
        budget and end on violated constraints, whose result is rejected.
        """
        r = self.radius_m
        reach = (r + math.sqrt((r - self.inset_m) ** 2 + 1e-12)) * (1.0 + 1e-9) + 1e-12
        ends = [(attach[0], 0, self.start), (attach[1], self.m - 1, self.goal)]
        for attached, circle, end in ends:
            if attached:
                mine = self.stacked[self.owner == circle]
                if len(mine) and float(np.max(np.hypot(*(mine - end).T))) > reach:
                    return True
        return False

    def containment_jacobian(self, x: np.ndarray, attach: _Attach) -> np.ndarray:
        """Exact Jacobian of :meth:`containment`, ``(vertices, variables)`` [m, m^2/rad]."""
        c = self.decode(x, attach)
        diff = -2.0 * (c[self.owner] - self.stacked)  # d/d(centre) per vertex
        jac = np.zeros((len(self.stacked), len(x)))
        rows = np.arange(len(self.stacked))
        lo = 1 if attach[0] else 0
        free = np.ones(len(rows), dtype=bool)
        ends = [(attach[0], 0, 0), (attach[1], self.m - 1, len(x) - 1)]
        for attached, circle, var in ends:
            if attached:  # centre = end - r (cos t, sin t): d centre / dt = r (sin t, -cos t)
                mine = self.owner == circle
                dc = self.radius_m * np.array([math.sin(x[var]), -math.cos(x[var])])
                jac[rows[mine], var] = diff[mine] @ dc
                free &= ~mine
        col = lo + 2 * (self.owner[free] - lo)
        jac[rows[free], col] = diff[free, 0]
        jac[rows[free], col + 1] = diff[free, 1]
        return jac

    def initial(self, attach: _Attach) -> np.ndarray:
        """The variables of the starting centres."""
        x = [np.asarray(c) for c in self.centres0]
        if attach[0]:
            x[0] = np.array([_angle(self.start - self.centres0[0])])
        if attach[1]:
            x[-1] = np.array([_angle(self.goal - self.centres0[-1])])
        return np.concatenate(x) if x else np.zeros(0)

    def length(self, x: np.ndarray, attach: _Attach, lead: _Lead,
               proxy: bool = False) -> float:
        """Chain length [m], 1e6 where the chain does not exist (the SLSQP objective).

        With ``proxy`` the length of the proxy chain (see :meth:`chain`).
        """
        try:
            res = self.scalar_length(x, attach, lead, proxy=proxy)
        except _BackwardArcError:
            return TUNING.failed_length_m
        return TUNING.failed_length_m if res is None else res

    def scalar_length(self, x: np.ndarray, attach: _Attach, lead: _Lead,
                      proxy: bool = False) -> float | None:
        """``chain(x, attach, lead, proxy)[0]`` bit for bit, without building pieces [m].

        The variables are decoded by the same operations as :meth:`decode` and the
        length is :func:`~wmr_opt.planning.smoothing.chain_length.chain_length`;
        ``None`` where :meth:`chain` is ``None`` (and it raises where :meth:`chain`
        raises, the index not shifted).
        """
        xs = x.tolist()
        r = self.radius_m
        signs, turns = self.signs.tolist(), self.turns.tolist()
        start = (float(self.start[0]), float(self.start[1]))
        goal = (float(self.goal[0]), float(self.goal[1]))
        lo = 1 if attach[0] else 0
        hi = len(xs) - (1 if attach[1] else 0)
        centres = list(zip(xs[lo:hi:2], xs[lo + 1:hi:2], strict=True))
        lead_in, lead_out = lead, None
        if attach[0]:
            lead_in = (xs[0] + signs[0] * math.pi / 2, signs[0])
        if attach[1]:
            lead_out = (xs[-1] + signs[-1] * math.pi / 2, signs[-1])
        m = self.m
        first, last = (1 if attach[0] else 0), m - (1 if attach[1] else 0)
        return chain_length(start, goal, centres, signs[first:last], turns[first:last], r,
                            lead_in, lead_out, self.rate_per_m2, proxy)


def _place_circles(layout: _CircleLayout, attach: _Attach, lead: _Lead,
                   budget: WorkBudget | None = None) -> tuple[_Chain | None, int | None]:
    """Optimise the centres for one attachment and lead-in; also a backward arc's index.

    SLSQP minimises the proxy length (``TUNING.slsqp_proxy``), then the exact one from
    there (``TUNING.slsqp_exact``), each within what is left of ``budget`` (none once it
    is spent; the exact run cut short keeps its best feasible centres). The gradient
    is exact (complex steps, :class:`~.chain_gradient.LengthGradient`); a run whose
    line search stalls is stopped (:class:`~.budget.MeteredRun`), and each run starts
    from and ends on centres put back inside the constraints
    (:meth:`_CircleLayout.restore`).
    """
    from scipy.optimize import minimize

    x0 = layout.initial(attach)
    if budget is not None and budget.exhausted:
        return None, None  # not the unoptimised starting centres
    try:  # the chain's existence at the start by its length alone (no pieces built)
        if layout.scalar_length(x0, attach, lead) is None:
            return None, None
    except _BackwardArcError as err:  # indexed among the unattached circles: shifted
        return None, err.index + (1 if attach[0] else 0)
    if layout.cannot_attach(attach):
        return None, None  # what the runs would end with, without spending the budget
    x = x0
    # with clothoids, the smooth proxy length first (cheap), then the exact length
    objectives = [True, False] if math.isfinite(layout.rate_per_m2) else [False]
    for proxy in objectives:
        if not len(x0):
            break
        if budget is not None and budget.exhausted:
            break  # the query's optimiser budget is spent: the best centres so far
        maxiter, ftol = TUNING.slsqp_proxy if proxy else TUNING.slsqp_exact
        x = layout.restore(x, attach)
        # the exact gradient by complex steps (a finite difference where it has none)
        batch = BatchLengths(layout, attach, lead, proxy)
        run = MeteredRun(layout.length, batch, budget, LengthGradient(layout, batch))
        try:
            res = minimize(run.fun, x, args=(attach, lead, proxy), method="SLSQP",
                           jac=run.jac,
                           constraints=[{"type": "ineq", "fun": layout.containment,
                                         "jac": layout.containment_jacobian,
                                         "args": (attach,)}],
                           callback=run.callback,
                           options={"maxiter": maxiter, "ftol": ftol, "workers": run.workers})
            # the run's end, or the shortest centres it evaluated (a run stopped on a
            # stalled line search ends where the chain may not exist)
            ends = [res.x] + ([run.best[1]] if run.best is not None else [])
            for end in ends:
                found = layout.restore(end, attach)
                if layout.length(found, attach, lead) < layout.length(x, attach, lead) \
                        and np.all(layout.containment(found, attach) >= -1e-12):
                    x = found
        except (ValueError, FloatingPointError):  # pragma: no cover
            pass
    if not np.all(layout.containment(x, attach) >= -1e-12):
        return None, None
    try:
        return layout.chain(x, attach, lead), None
    except _BackwardArcError:
        return None, None


def _solve_circles(pts: np.ndarray, groups: list[tuple[int, int, float]], unit: np.ndarray,
                   turn: np.ndarray, radius_m: float, inset_m: float,
                   start_heading_rad: float | None, rate_per_m2: float = math.inf,
                   origin: np.ndarray | None = None, budget: WorkBudget | None = None
                   ) -> tuple[_Chain | None, int | None]:
    """Place the circles of :func:`tangent_circle_path`; also the first backward arc.

    Without a start heading, a start or goal too close to its corner lies inside the
    circle; the modes that put it on the circle are tried only when the plain one
    fails. With a heading, lead-in arcs turning left and right are both tried. With
    ``origin`` the path starts there instead of at ``pts[0]``.
    """
    centres0 = _initial_centres(pts, groups, unit, radius_m, inset_m)
    if centres0 is None:
        return None, None
    layout = _CircleLayout.of(pts, groups, turn, radius_m, inset_m, centres0, rate_per_m2)
    if origin is not None:
        layout = dataclasses.replace(layout, start=np.asarray(origin, dtype=float))
    m = layout.m
    leads: list[_Lead] = [None]
    if start_heading_rad is not None:
        leads = [(start_heading_rad, 1.0), (start_heading_rad, -1.0)]
    modes: list[_Attach] = [(False, False)]
    if start_heading_rad is None and m > 0:
        modes += [(True, False), (False, True)] + ([(True, True)] if m > 1 else [])
    best: _Chain | None = None
    backward: int | None = None
    for attach in modes:
        for lead in leads:
            found, back = _place_circles(layout, attach, lead, budget)
            if backward is None:
                backward = back
            if found is not None and (best is None or found[0] < best[0]):
                best = found
        if best is not None:
            break  # the attached modes are only for when the plain one fails
    return best, backward
