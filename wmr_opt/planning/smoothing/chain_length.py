"""The tangent chain defined once for scalars, and its length: the circles' objective.

:func:`settle` is the chain: the lines tangent to consecutive circles and the turns on
them, the clothoids' geometry found by fixed-point iteration, on Python floats (the
squared line lengths by :func:`numpy.vecdot`, the kernel of ``v @ v``, which fuses a
multiply-add). Both the chain's pieces
(:func:`~wmr_opt.planning.smoothing.tangent_circles._fixed_chain`) and its length
(:func:`chain_length`, which SLSQP evaluates thousands of times per placement, without
building pieces; the sums left to right, :func:`~.corners.sequential_sum`) are of it,
so the length is bit for bit the built chain's (checked by
``tests/planning/test_planning_smoothing_fast.py`` and
``tests/planning/test_planning_chain_forms.py``). The array form for many points at
once is :func:`~.chain_batch.chain_rows`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple, TypeVar

import numpy as np
from scipy.special import fresnel

from wmr_opt.planning.smoothing.constants import TUNING
from wmr_opt.planning.smoothing.corners import (
    _BackwardArcError,
    _chain_length,
    _lead_too_short,
    _short_lead_half,
    full_turn,
    sequential_sum,
)
from wmr_opt.planning.smoothing.pieces import HalfTurn

_Node = tuple[float, float, float]  # centre x, y [m] and signed tangency radius [m]
#: A corner turn: clothoid radius, length [m] and turn [rad], then the tangency distance
#: and offset of :func:`~.corners.corner_geometry` [m].
_Geo = tuple[float, float, float, float, float]
_TWO_PI = 2 * math.pi
_T = TypeVar("_T")


def chain_length(start: tuple[float, float], goal: tuple[float, float],
                 centres: list[tuple[float, float]], signs: list[float], turns: list[float],
                 radius_m: float, lead_in: tuple[float, float] | None = None,
                 lead_out: tuple[float, float] | None = None,
                 rate_per_m2: float = math.inf, proxy: bool = False) -> float | None:
    """Length of the tangent chain of :func:`~.tangent_circles._tangent_chain` [m].

    Parameters
    ----------
    start, goal : tuple of float
        End points [m].
    centres : list of tuple of float
        Circle centres [m].
    signs : list of float
        +1 for a circle travelled counter-clockwise, -1 clockwise.
    turns : list of float
        The polyline's turn at each circle [rad].
    radius_m : float
        Circle radius [m].
    lead_in, lead_out : tuple of float, optional
        ``(heading_rad, sign)`` of a lead-in (lead-out) turn.
    rate_per_m2 : float
        ``|d kappa / ds|`` of the clothoids [1/m^2].
    proxy : bool
        The proxy length (full clothoids everywhere, no fixed-point iteration) instead
        of the exact one.

    Returns
    -------
    float or None
        The length, equal bit for bit to ``_tangent_chain(...)[0]`` (with
        ``iterations=0, length_only=True`` for the proxy); ``None`` where that is
        ``None``.

    Raises
    ------
    _BackwardArcError
        Where :func:`~.tangent_circles._tangent_chain` raises it.
    """
    iterations = 0 if proxy else TUNING.chain_iterations
    return with_short_lead(
        lambda adapt: _fixed_length(start, goal, centres, signs, turns, radius_m, lead_in,
                                    lead_out, rate_per_m2, iterations, adapt),
        lead_in is not None and iterations > 0 and math.isfinite(rate_per_m2))


def with_short_lead(chain: Callable[[bool], _T | None], may_adapt: bool) -> _T | None:
    """``chain(False)``, else (where that is ``None``) the short lead-in's ``chain(True)``.

    When the chain with full lead-in clothoids does not exist (e.g. the lead-in turn is
    smaller than its clothoid's turn), a lead-in whose curvature at the start is
    lowered until its single clothoid makes the whole turn is tried (``adapt_lead`` of
    :func:`settle`); chains that exist with the full lead-in are unchanged.

    Parameters
    ----------
    chain : callable
        ``chain(adapt_lead)``: the chain (its length or pieces), ``None`` if none.
    may_adapt : bool
        Whether a second pass can differ (a lead-in, iterations, a finite rate).

    Returns
    -------
    object or None
        The first pass's chain, else the second's where ``may_adapt``.
    """
    first = chain(False)
    if first is not None or not may_adapt:
        return first
    return chain(True)


def _lines(nodes: list[_Node], offsets: list[float]) -> tuple[list[float], list[float]] | None:
    """Directions [rad] and lengths [m] of the lines between nodes (``_chain_lines``)."""
    vx = [b[0] - a[0] for a, b in zip(nodes[:-1], nodes[1:], strict=True)]
    vy = [b[1] - a[1] for a, b in zip(nodes[:-1], nodes[1:], strict=True)]
    v = np.empty((len(vx), 2))  # C-contiguous rows: the kernel of a single ``v @ v``
    v[:, 0] = vx
    v[:, 1] = vy
    sq = np.vecdot(v, v).tolist()
    dirs: list[float] = []
    lam: list[float] = []
    for j in range(len(vx)):
        off = nodes[j + 1][2] - nodes[j][2]
        d2 = sq[j] - off * off
        if d2 <= 0.0:
            return None
        ln = math.sqrt(d2) - offsets[j] - offsets[j + 1]
        if ln < 0.0:
            return None
        dirs.append(math.atan2(vy[j], vx[j]) - math.atan2(off, math.sqrt(d2)))
        lam.append(ln)
    return dirs, lam


class Settled(NamedTuple):
    """A chain whose clothoid geometry has settled: what its length and pieces are of.

    Attributes
    ----------
    nodes : list
        The end points or lead circles and the corner circles (centre x, y and signed
        tangency radius [m]).
    dirs, lam : list of float
        The lines' directions [rad] and lengths [m].
    sweeps : list of float
        The corners' turns [rad].
    geo : list
        The corners' geometry (:data:`_Geo`) of those sweeps.
    lead_half : HalfTurn
        The lead-in's clothoid.
    h_in : tuple of float or None
        The lead-in heading's unit vector (``None`` without a lead-in).
    """

    nodes: list[_Node]
    dirs: list[float]
    lam: list[float]
    sweeps: list[float]
    geo: list[_Geo]
    lead_half: HalfTurn
    h_in: tuple[float, float] | None


def settle(start: tuple[float, float], goal: tuple[float, float],
           centres: list[tuple[float, float]], signs: list[float], turns: list[float],
           radius_m: float, lead_in: tuple[float, float] | None,
           lead_out: tuple[float, float] | None, rate_per_m2: float,
           iterations: int, adapt_lead: bool) -> Settled | None:
    """The fixed-point iteration of a tangent chain's clothoid geometry, on floats.

    The one definition of the chain's lines and turns: its length
    (:func:`chain_length`) and its pieces (``tangent_circles._fixed_chain``) are both
    of this state. Parameters as :func:`chain_length`'s, with ``iterations`` (0: the
    proxy, every turn with full clothoids) and ``adapt_lead`` (the short lead-in of
    the second pass).

    Returns
    -------
    Settled or None
        The settled chain; ``None`` where a line does not exist, a corner turns more
        than 90 degrees off the polyline's turn, or the iteration does not converge.

    Raises
    ------
    _BackwardArcError
        Where the first corner off turns backwards (its sweep above 270 degrees).
    """
    full = full_turn(radius_m, rate_per_m2)
    m = len(centres)
    first: _Node | None = None
    last: _Node | None = None
    h_in: tuple[float, float] | None = None
    if lead_in is not None:
        h_in = (math.cos(lead_in[0]), math.sin(lead_in[0]))
    if lead_out is not None:
        ox, oy = math.cos(lead_out[0]), math.sin(lead_out[0])
        c = lead_out[1] * radius_m
        last = (goal[0] + c * -oy, goal[1] + c * ox, lead_out[1] * full.y_centre)
    geo = [(full.radius, full.length, full.turn, full.y_centre, full.x_centre)] * m
    lead_half = full
    for _ in range(max(iterations, 1)):
        if lead_in is not None and h_in is not None:
            c = lead_in[1] * lead_half.radius
            first = (start[0] + c * -h_in[1], start[1] + c * h_in[0],
                     lead_in[1] * lead_half.y_centre)
        nodes = [first or (start[0], start[1], 0.0)] \
            + [(centres[j][0], centres[j][1], signs[j] * geo[j][3]) for j in range(m)] \
            + [last or (goal[0], goal[1], 0.0)]
        offsets = [lead_half.x_centre if first else 0.0] + [g[4] for g in geo] \
            + [full.x_centre if last else 0.0]
        lines = _lines(nodes, offsets)
        if lines is None:
            return None
        dirs, lam = lines
        sweeps = [(signs[k] * (dirs[k + 1] - dirs[k])) % _TWO_PI for k in range(m)]
        for k in range(m):
            if abs(sweeps[k] - abs(turns[k])) > math.pi / 2:
                if sweeps[k] > 1.5 * math.pi:
                    raise _BackwardArcError(k)
                return None
        if iterations == 0:  # the proxy: geo is still the full turns'
            return Settled(nodes, dirs, lam, sweeps, geo, lead_half, h_in)
        new = _corner_geometries(radius_m, rate_per_m2, sweeps, full)
        change = max([abs(a[3] - b[3]) + abs(a[4] - b[4]) for a, b in zip(new, geo,
                                                                          strict=True)],
                     default=0.0)
        geo = new
        if adapt_lead and lead_in is not None:
            lead_sweep = (lead_in[1] * (dirs[0] - lead_in[0])) % _TWO_PI
            new_lead = _short_lead_half(full, rate_per_m2, lead_sweep)
            change += abs(new_lead.x_centre - lead_half.x_centre) \
                + abs(new_lead.y_centre - lead_half.y_centre)
            lead_half = new_lead
        if change <= TUNING.chain_settled_m:
            return Settled(nodes, dirs, lam, sweeps, geo, lead_half, h_in)
    return None


def _fixed_length(start: tuple[float, float], goal: tuple[float, float],
                  centres: list[tuple[float, float]], signs: list[float], turns: list[float],
                  radius_m: float, lead_in: tuple[float, float] | None,
                  lead_out: tuple[float, float] | None, rate_per_m2: float,
                  iterations: int, adapt_lead: bool) -> float | None:
    r"""The length of the :func:`settle`\ d chain [m] (``None``: no chain)."""
    st = settle(start, goal, centres, signs, turns, radius_m, lead_in, lead_out, rate_per_m2,
                iterations, adapt_lead)
    if st is None:
        return None
    full = full_turn(radius_m, rate_per_m2)
    if iterations == 0:  # geo is still the full turns'
        return _chain_length(lead_in, lead_out, st.dirs, st.lam, st.sweeps,
                             [(full, full.y_centre, full.x_centre)] * len(centres), full,
                             st.lead_half)
    return _pieces_length(st, full, lead_out)


def _corner_geometries(radius_m: float, rate_per_m2: float, sweeps: list[float],
                       full: HalfTurn) -> list[_Geo]:
    """``corner_geometry(radius_m, rate_per_m2, sweep, full)`` of every corner, by its operations.

    The half turns of the small sweeps take one :func:`scipy.special.fresnel` call on
    an array (the same scalar kernel per element) instead of one call each.
    """
    out: list[_Geo] = []
    small: list[tuple[int, float, float, float]] = []
    args: list[float] = []
    for k, sw in enumerate(sweeps):
        if sw >= 2.0 * full.turn or full.length == 0.0:
            out.append((full.radius, full.length, full.turn, full.y_centre, full.x_centre))
        elif sw <= 0.0:  # half_turn(radius_m, inf): no clothoid
            out.append((radius_m, 0.0, 0.0, radius_m, 0.0))
        else:
            peak = 1.0 / math.sqrt(rate_per_m2 * sw)
            length = 1.0 / (peak * rate_per_m2)  # half_turn(peak, rate_per_m2)
            scale = math.sqrt(math.pi / (1.0 / (peak * length)))
            small.append((k, peak, length, scale))
            args.append(length / scale)
            out.append((0.0, 0.0, 0.0, 0.0, 0.0))  # filled in below
    if small:
        s_end, c_end = fresnel(np.array(args))
        for (k, peak, length, scale), s, c in zip(small, s_end.tolist(), c_end.tolist(),
                                                  strict=True):
            tau = length / (2.0 * peak)
            x_centre = scale * c - peak * math.sin(tau)
            y_centre = scale * s + peak * math.cos(tau)
            shift = peak - radius_m
            sw = sweeps[k]
            out[k] = (peak, length, tau, y_centre - shift * math.cos(sw / 2),
                      x_centre + shift * math.sin(sw / 2))
    return out


def _turn_lengths(out: list[float], half: tuple[float, float, float], sweep_rad: float,
                  lead_in: bool, lead_out: bool) -> None:
    """Append the lengths of ``turn_pieces(...)``'s pieces (those of positive length).

    ``half`` is the clothoid's radius, length [m] and turn [rad].
    """
    radius, length, turn = half
    arc = sweep_rad - turn * (int(lead_in) + int(lead_out))
    parts = ([length] if lead_in else []) + [radius * arc] + ([length] if lead_out else [])
    out.extend(length for length in parts if length > 0.0)


def _pieces_length(st: Settled, full: HalfTurn, lead_out: tuple[float, float] | None
                   ) -> float | None:
    """The length ``_chain_pieces`` returns, summing its pieces' lengths in order [m]."""
    nodes, dirs, lam, sweeps, geo, lead_half, h_in = st
    lengths: list[float] = []
    if h_in is not None:
        sign = math.copysign(1.0, nodes[0][2])
        sweep = (sign * (dirs[0] - math.atan2(h_in[1], h_in[0]))) % _TWO_PI
        if _lead_too_short(sweep, lead_half, full):
            return None
        _turn_lengths(lengths, (lead_half.radius, lead_half.length, lead_half.turn),
                      max(sweep, lead_half.turn), False, True)
    m = len(geo)
    for j in range(len(nodes) - 1):
        if 1 <= j <= m:
            _turn_lengths(lengths, geo[j - 1][:3], sweeps[j - 1], True, True)
        lengths.append(lam[j])
    if lead_out is not None:
        sweep = (lead_out[1] * (lead_out[0] - dirs[-1])) % _TWO_PI
        if sweep < full.turn:
            return None
        _turn_lengths(lengths, (full.radius, full.length, full.turn), sweep, True, False)
    return sequential_sum(lengths)
