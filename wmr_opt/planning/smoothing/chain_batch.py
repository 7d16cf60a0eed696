"""Tangent chains as arrays, one row per point: the batched lengths and the gradient's.

The circle placement evaluates its objective (:meth:`~.tangent_circles._CircleLayout.length`)
on many points at once: the points of a forward difference (:class:`BatchLengths`) and
the rows of a complex-step gradient (:mod:`.chain_gradient`). Both are
:func:`chain_rows`, the chain of :func:`~.chain_length.settle` written once for arrays
and run in one of two algebras:

* :data:`REAL`: IEEE operations elementwise in numpy (as on scalars), the squared line
  lengths by :func:`numpy.vecdot`, the transcendental functions by :mod:`math` element
  by element and the Fresnel integrals by the same ufunc, so every value is
  bit-identical to the scalar one (``tests/planning/test_planning_smoothing_fast.py``);
  a point whose chain is rejected by the first pass and may need the short lead-in of
  the second is computed by the scalar function.
* :data:`COMPLEX_STEP` (:mod:`.chain_gradient`): complex arithmetic with the
  non-analytic operations replaced by their first-order extensions (``atan2``, the
  remainder, the Fresnel integrals, ``max(a, 0)`` by the branch of the real part).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.special import fresnel

from wmr_opt.planning.smoothing.constants import TUNING
from wmr_opt.planning.smoothing.corners import full_turn

_TWO_PI = 2 * math.pi
_Lead = tuple[np.ndarray, float] | None


def _elementwise(f: Callable[..., float], *arrays: np.ndarray) -> np.ndarray:
    """``f`` of :mod:`math` applied element by element (the scalar code's values)."""
    shape = arrays[0].shape
    flat = [a.ravel().tolist() for a in arrays]
    return np.array(list(map(f, *flat)), dtype=float).reshape(shape)


def _remainder(a: np.ndarray, b: float) -> np.ndarray:
    """Python's float ``a % b`` element by element."""
    shape = a.shape
    return np.array([v % b for v in a.ravel().tolist()], dtype=float).reshape(shape)


def _real_sq(vx: np.ndarray, vy: np.ndarray) -> np.ndarray:
    """``vx^2 + vy^2`` by :func:`numpy.vecdot` (the kernel of the scalar ``v @ v``)."""
    v = np.empty((*vx.shape, 2))
    v[..., 0], v[..., 1] = vx, vy
    return np.vecdot(v, v)


def _real_settled(new: list[np.ndarray], geo: list[np.ndarray]) -> np.ndarray:
    """Rows whose tangency distances and offsets changed by <= ``TUNING.chain_settled_m``."""
    change = (np.abs(new[3] - geo[3]) + np.abs(new[4] - geo[4])).max(axis=1, initial=0.0)
    return change <= TUNING.chain_settled_m


def _c_atan2(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``atan2(y, x)`` to first order in the imaginary parts [rad]."""
    yr, xr = y.real, x.real
    return np.arctan2(yr, xr) + 1j * (xr * y.imag - yr * x.imag) / (xr * xr + yr * yr)


def _c_mod(a: np.ndarray, b: float) -> np.ndarray:
    """``a % b`` of the real part; the imaginary part kept (the derivative is 1)."""
    return np.mod(a.real, b) + 1j * a.imag


def _c_fresnel(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fresnel ``S`` and ``C`` to first order in the imaginary part."""
    s, c = fresnel(z.real)
    arg = 0.5 * math.pi * z.real * z.real
    return s + 1j * z.imag * np.sin(arg), c + 1j * z.imag * np.cos(arg)


def _c_settled(new: list[np.ndarray], geo: list[np.ndarray]) -> np.ndarray:
    """Rows settled in their real parts and in their derivatives (the implicit one)."""
    change = (np.abs(new[3].real - geo[3].real) + np.abs(new[4].real - geo[4].real)).max(
        axis=1, initial=0.0)
    slope = (np.abs(new[3].imag - geo[3].imag) + np.abs(new[4].imag - geo[4].imag)).max(
        axis=1, initial=0.0) / TUNING.complex_step
    return (change <= TUNING.chain_settled_m) & (slope <= TUNING.gradient_settled)


@dataclass(frozen=True)
class Algebra:
    """The operations :func:`chain_rows` computes a chain with.

    Every branch (a rejection, a clothoid's small or full turn, a piece of zero length)
    is decided on :attr:`real` of a value.

    Attributes
    ----------
    dtype : type
        ``float`` for real arithmetic, ``complex`` for complex steps.
    real : callable
        The real part of an array (the identity for real arithmetic).
    atan2, sin, cos : callable
        The angle [rad] of ``(y, x)`` and the trigonometric functions, elementwise.
    mod : callable
        ``mod(a, period)``: Python's float ``a % period`` (on the real part for complex
        steps).
    fresnel : callable
        The Fresnel integrals ``(S, C)`` of the clothoids, elementwise.
    square_norm : callable
        ``|(x, y)|^2`` of two arrays of components [m^2].
    settled : callable
        The rows whose iteration has settled (tangency distances and offsets changed by
        at most ``TUNING.chain_settled_m``; with complex steps their derivatives too),
        from the new values and the corners' geometry.
    """

    dtype: type
    real: Callable[[np.ndarray], np.ndarray]
    atan2: Callable[[np.ndarray, np.ndarray], np.ndarray]
    sin: Callable[[np.ndarray], np.ndarray]
    cos: Callable[[np.ndarray], np.ndarray]
    mod: Callable[[np.ndarray, float], np.ndarray]
    fresnel: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
    square_norm: Callable[[np.ndarray, np.ndarray], np.ndarray]
    settled: Callable[[list[np.ndarray], list[np.ndarray]], np.ndarray]

    def positive(self, a: np.ndarray) -> np.ndarray:
        """``a`` where its real part is positive, else 0 (a piece not built adds 0.0)."""
        return np.where(self.real(a) > 0.0, a, 0.0)

    def at_least(self, a: np.ndarray, floor: float) -> np.ndarray:
        """``max(a, floor)`` by the branch of the real part (numpy's for real values)."""
        if self.dtype is float:
            return np.maximum(a, floor)
        return np.where(self.real(a) >= floor, a, floor)


#: Real arithmetic, bit-identical to the scalar chain (:func:`~.chain_length.settle`).
REAL = Algebra(float, lambda a: a, lambda y, x: _elementwise(math.atan2, y, x),
               lambda a: _elementwise(math.sin, a), lambda a: _elementwise(math.cos, a),
               _remainder, fresnel, _real_sq, _real_settled)
#: Complex steps: the imaginary parts carry the first derivatives.
COMPLEX_STEP = Algebra(complex, lambda a: a.real, _c_atan2, np.sin, np.cos, _c_mod,
                       _c_fresnel, lambda vx, vy: vx * vx + vy * vy, _c_settled)


class BatchLengths:
    """A map-like callable evaluating a layout's objective on many points.

    Parameters
    ----------
    layout : _CircleLayout
        The circle layout (:class:`~wmr_opt.planning.smoothing.tangent_circles._CircleLayout`).
    attach : tuple of bool
        Whether the first (last) circle passes through the start (goal).
    lead : tuple of float or None
        ``(heading_rad, sign)`` of the lead-in, if any.
    proxy : bool
        The proxy length instead of the exact one.
    """

    def __init__(self, layout: Any, attach: tuple[bool, bool],
                 lead: tuple[float, float] | None, proxy: bool) -> None:
        self.layout = layout
        self.attach = attach
        self.lead = lead
        self.proxy = proxy

    def __call__(self, func: Callable[[np.ndarray], Any], points: Iterable[np.ndarray]
                 ) -> list[np.ndarray]:
        """The objective at each point, as ``func`` (scipy's wrapper of it) returns it.

        Parameters
        ----------
        func : callable
            scipy's wrapper of :meth:`_CircleLayout.length` (not called).
        points : iterable of numpy.ndarray
            The points (variables).

        Returns
        -------
        list of numpy.ndarray
            ``numpy.atleast_1d`` of each length [m] (``1e6`` where no chain exists).
        """
        del func
        xs = [np.asarray(x, dtype=float) for x in points]
        if not xs:
            return []
        values = self.lengths(np.vstack(xs))
        return [np.atleast_1d(v) for v in values]

    def lengths(self, x: np.ndarray) -> list[float]:
        """``layout.length(x[b], attach, lead, proxy)`` for every row ``b`` [m]."""
        out, _valid, retry = chain_rows(REAL, self.layout, x, self.attach, self.lead,
                                        self.proxy)
        values = np.where(_valid, out, TUNING.failed_length_m).tolist()
        for k in np.nonzero(retry)[0]:  # may need the short lead-in: the scalar code
            values[k] = self.layout.length(x[k], self.attach, self.lead, self.proxy)
        return values


def chain_rows(alg: Algebra, layout: Any, x: np.ndarray, attach: tuple[bool, bool],
               lead: tuple[float, float] | None, proxy: bool
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The chain length of every row of variables ``x`` in the algebra ``alg`` [m].

    Parameters
    ----------
    alg : Algebra
        :data:`REAL` or :data:`COMPLEX_STEP`.
    layout : _CircleLayout
        The circle layout.
    x : numpy.ndarray
        ``(b, n)`` variables, one point a row (of ``alg.dtype``).
    attach, lead, proxy
        As :meth:`~.tangent_circles._CircleLayout.length`'s.

    Returns
    -------
    lengths, valid, retry : numpy.ndarray
        The lengths (meaningful where ``valid``: the chain exists without the short
        lead-in), and the rows the scalar second pass with the short lead-in may change
        (rejected without a backward arc, with a lead-in, a finite rate and the exact
        length).
    """
    signs, turns = layout.signs.tolist(), layout.turns.tolist()
    b = x.shape[0]
    lo = 1 if attach[0] else 0
    hi = x.shape[1] - (1 if attach[1] else 0)
    first, last = lo, layout.m - (1 if attach[1] else 0)
    lead_in = lead_out = None
    if attach[0]:
        lead_in = (x[:, 0] + signs[0] * math.pi / 2, signs[0])
    elif lead is not None:
        lead_in = (np.full(b, float(lead[0]), dtype=alg.dtype), float(lead[1]))
    if attach[1]:
        lead_out = (x[:, -1] + signs[-1] * math.pi / 2, signs[-1])
    return _batch_fixed(alg, layout.start, layout.goal, x[:, lo:hi:2], x[:, lo + 1:hi:2],
                        signs[first:last], turns[first:last], layout.radius_m, lead_in,
                        lead_out, layout.rate_per_m2, proxy)


def _batch_fixed(alg: Algebra, start: np.ndarray, goal: np.ndarray, cx: np.ndarray,
                 cy: np.ndarray, signs: list[float], turns: list[float], radius_m: float,
                 lead_in: _Lead, lead_out: _Lead, rate_per_m2: float, proxy: bool
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lengths of ``b`` chains (``_fixed_length`` without the adapted lead-in) [m].

    Returns the lengths, which rows are valid and which the second pass with the short
    lead-in may change (see :func:`chain_rows`).
    """
    full = full_turn(radius_m, rate_per_m2)
    b, m = cx.shape
    sgn = np.array(signs, dtype=float)
    iterations = 0 if proxy else TUNING.chain_iterations
    r0, off0, rl, offl, sq_len, heading = _lines_fixed(alg, start, goal, cx, cy, full,
                                                       radius_m, lead_in, lead_out)
    # per row and corner: clothoid radius, length, turn; tangency distance, offset
    geo = _full_geometry(alg, full, b, m)
    failed = np.zeros(b, dtype=bool)
    backward = np.zeros(b, dtype=bool)
    done = np.zeros(b, dtype=bool)
    state: dict[str, np.ndarray] = {}
    end_offsets = (np.full(b, off0), np.full(b, offl))
    abs_turns = np.abs(np.array(turns, dtype=float))
    for _ in range(max(iterations, 1)):
        act = ~(failed | done)
        if not act.any():
            break
        rad = np.column_stack([r0, sgn * geo[3], rl])
        offs = np.column_stack([end_offsets[0], geo[4], end_offsets[1]])
        off = np.diff(rad, axis=1)
        d2 = sq_len - off * off
        real_d2 = alg.real(d2)
        root = np.sqrt(np.where(real_d2 > 0.0, d2, 1.0))
        lam = root - offs[:, :-1] - offs[:, 1:]
        bad = ((real_d2 <= 0.0) | (alg.real(lam) < 0.0)).any(axis=1)
        dirs = heading - alg.atan2(off, root)
        sweeps = alg.mod(sgn * (dirs[:, 1:] - dirs[:, :-1]), _TWO_PI)
        real_sweeps = alg.real(sweeps)
        off_turn = np.abs(real_sweeps - abs_turns) > math.pi / 2
        any_off = off_turn.any(axis=1)
        rejected = bad | any_off
        if rejected.any():
            failed |= act & rejected
            backward |= act & _backward(real_sweeps, off_turn, any_off, bad)
            act &= ~rejected
            if not act.any():
                break
        if iterations == 0:
            state = {"dirs": dirs, "lam": lam, "sweeps": sweeps}
            done |= act
            break
        new = _corner_arrays(alg, radius_m, rate_per_m2, sweeps, full, act)
        conv = act & alg.settled(new, geo)
        geo = _rows(act, new, geo)  # the rows still iterating take the new geometry
        current = {"dirs": dirs, "lam": lam, "sweeps": sweeps}
        state = _rows(conv, current, state) if state else current
        done |= conv
    failed |= ~done  # not converged within the iterations
    may_retry = (lead_in is not None) & math.isfinite(rate_per_m2) & (not proxy)
    retry = failed & ~backward & may_retry
    if not done.any():
        return np.zeros(b, dtype=alg.dtype), np.zeros(b, dtype=bool), retry
    total, ok = _totals(alg, state, geo, full, lead_in, lead_out, proxy, b, m)
    retry |= done & ~ok & may_retry
    return total, done & ok, retry


def _rows(take: np.ndarray, new: Any, old: Any) -> Any:
    """Rows ``take`` of ``new``, the others of ``old`` (lists or dicts of ``(b, ...)`` arrays)."""
    if take.all():
        return new
    if not take.any():
        return old
    mask = take[:, None]
    if isinstance(new, dict):
        return {k: np.where(mask, v, old[k]) for k, v in new.items()}
    return [np.where(mask, a, b) for a, b in zip(new, old, strict=True)]


def _full_geometry(alg: Algebra, full: Any, b: int, m: int) -> list[np.ndarray]:
    """Every corner's geometry with full clothoids: radius, length, turn, tangency, offset."""
    return [np.full((b, m), g, dtype=alg.dtype)
            for g in (full.radius, full.length, full.turn, full.y_centre, full.x_centre)]


def _lines_fixed(alg: Algebra, start: np.ndarray, goal: np.ndarray, cx: np.ndarray,
                 cy: np.ndarray, full: Any, radius_m: float, lead_in: _Lead, lead_out: _Lead
                 ) -> tuple[np.ndarray, float, np.ndarray, float, np.ndarray, np.ndarray]:
    """What the iterations do not change: the end nodes, the lines' squared lengths, headings.

    Returns the signed tangency radius and offset of the first and of the last node
    (0 for a point), the squared centre distances [m^2] and the directions [rad] between
    consecutive nodes, per row.
    """
    b, m = cx.shape
    ends = []
    for point, lead, radius, half in ((start, lead_in, full.radius, full),
                                      (goal, lead_out, radius_m, full)):
        if lead is None:
            ends.append((np.full(b, float(point[0]), dtype=alg.dtype),
                         np.full(b, float(point[1]), dtype=alg.dtype), np.zeros(b), 0.0))
            continue
        hx, hy = alg.cos(lead[0]), alg.sin(lead[0])
        c = lead[1] * radius
        ends.append((point[0] + c * -hy, point[1] + c * hx,
                     np.full(b, lead[1] * half.y_centre), half.x_centre))
    (xs, ys, r0, off0), (xl, yl, rl, offl) = ends
    nx = np.column_stack([xs] + [cx[:, j] for j in range(m)] + [xl])
    ny = np.column_stack([ys] + [cy[:, j] for j in range(m)] + [yl])
    vx, vy = np.diff(nx, axis=1), np.diff(ny, axis=1)
    return r0, off0, rl, offl, alg.square_norm(vx, vy), alg.atan2(vy, vx)


def _backward(sweeps: np.ndarray, off: np.ndarray, any_off: np.ndarray, bad: np.ndarray
              ) -> np.ndarray:
    """Rows rejected by a backward arc: as the scalar loop, the first corner off decides.

    ``off`` marks the corners whose sweep is more than 90 degrees off the polyline's
    turn; the first of them is backward when its sweep exceeds 270 degrees; a row
    already rejected by its lines (``bad``) is not backward.
    """
    if sweeps.shape[1] == 0:
        return np.zeros_like(bad)
    firstk = np.argmax(off, axis=1)
    return any_off & (sweeps[np.arange(len(sweeps)), firstk] > 1.5 * math.pi) & ~bad


def _corner_arrays(alg: Algebra, radius_m: float, rate_per_m2: float, sweeps: np.ndarray,
                   full: Any, act: np.ndarray) -> list[np.ndarray]:
    """``_corner_geometries`` of every row and corner (rows not ``act`` left as full)."""
    b, m = sweeps.shape
    out = _full_geometry(alg, full, b, m)
    if full.length == 0.0 or m == 0:
        return out
    sw = alg.real(sweeps)
    big = sw >= 2.0 * full.turn
    zero = ~big & (sw <= 0.0)
    small = ~big & ~zero & act[:, None]
    if zero.any():
        for k, val in enumerate((radius_m, 0.0, 0.0, radius_m, 0.0)):
            out[k] = np.where(zero, val, out[k])
    if not small.any():
        return out
    s = sweeps[small]
    peak = 1.0 / np.sqrt(rate_per_m2 * s)
    length = 1.0 / (peak * rate_per_m2)
    scale = np.sqrt(math.pi / (1.0 / (peak * length)))
    s_end, c_end = alg.fresnel(length / scale)
    tau = length / (2.0 * peak)
    x_centre = scale * c_end - peak * alg.sin(tau)
    y_centre = scale * s_end + peak * alg.cos(tau)
    shift = peak - radius_m
    half = s / 2
    vals = (peak, length, tau, y_centre - shift * alg.cos(half),
            x_centre + shift * alg.sin(half))
    for k, val in enumerate(vals):
        out[k][small] = val
    return out


def _totals(alg: Algebra, state: dict[str, np.ndarray], geo: list[np.ndarray], full: Any,
            lead_in: _Lead, lead_out: _Lead, proxy: bool, b: int, m: int
            ) -> tuple[np.ndarray, np.ndarray]:
    """Chain lengths summed term by term in the scalar code's order, and which exist."""
    dirs, lam, sweeps = state["dirs"], state["lam"], state["sweeps"]
    ok = np.ones(b, dtype=bool)
    total = np.zeros(b, dtype=alg.dtype)
    if proxy:  # _chain_length: the lines, then the corners' full turns, then the leads
        for j in range(m + 1):
            total = total + lam[:, j]
        turns = np.zeros(b, dtype=alg.dtype)
        for j in range(m):
            turns = turns + (2 * full.length + full.radius
                             * alg.at_least(sweeps[:, j] - 2 * full.turn, 0.0))
        total = total + turns
        leads = []
        if lead_in is not None:
            leads.append(alg.mod(lead_in[1] * (dirs[:, 0] - lead_in[0]), _TWO_PI))
        if lead_out is not None:
            leads.append(alg.mod(lead_out[1] * (lead_out[0] - dirs[:, -1]), _TWO_PI))
        for sweep in leads:
            ok &= ~(alg.real(sweep) < full.turn)
            total = total + (1 * full.length + full.radius
                             * alg.at_least(sweep - 1 * full.turn, 0.0))
        return total, ok
    terms: list[np.ndarray] = []
    if lead_in is not None:
        sign = math.copysign(1.0, lead_in[1] * full.y_centre)
        h = alg.atan2(alg.sin(lead_in[0]), alg.cos(lead_in[0]))
        sweep = alg.mod(sign * (dirs[:, 0] - h), _TWO_PI)
        ok &= ~(alg.real(sweep) < full.turn)
        terms += [full.radius * (alg.at_least(sweep, full.turn) - full.turn * 1),
                  np.full(b, full.length)]
    for j in range(m + 1):
        if j >= 1:
            r, ln, tu = geo[0][:, j - 1], geo[1][:, j - 1], geo[2][:, j - 1]
            terms += [ln, r * (sweeps[:, j - 1] - tu * 2), ln]
        terms.append(lam[:, j])  # >= 0: a line is always a piece
    if lead_out is not None:
        sweep = alg.mod(lead_out[1] * (lead_out[0] - dirs[:, -1]), _TWO_PI)
        ok &= ~(alg.real(sweep) < full.turn)
        terms += [np.full(b, full.length), full.radius * (sweep - full.turn * 1)]
    # a piece of length <= 0 is not built (adding 0.0 changes nothing); the pieces are
    # summed left to right from 0 (numpy's accumulate is sequential): the scalar order
    pieces = alg.positive(np.column_stack([total, *np.broadcast_arrays(*terms)]))
    return np.cumsum(pieces, axis=1)[:, -1], ok
