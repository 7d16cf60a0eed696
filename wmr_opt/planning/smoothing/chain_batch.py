"""The lengths of many tangent chains at once: the points of a finite-difference gradient.

The circle placement's gradient is exact (:mod:`.chain_gradient`) except where that
has none (no plain chain at the point); there it is a forward difference: one
chain length per variable, each point differing from the current one in one
variable. :class:`BatchLengths` is the map they are evaluated with
(:class:`~.chain_gradient.LengthGradient`); it computes all of them together, array by array, by
the operations of :func:`~wmr_opt.planning.smoothing.chain_length.chain_length`:
additions, products, quotients and square roots elementwise in numpy (IEEE, as on
scalars), the squared line lengths by :func:`numpy.vecdot`, the transcendental
functions by :mod:`math` element by element and the Fresnel integrals by the same
ufunc. Every value is bit-identical to the scalar one (a point whose chain is
rejected by the first pass and may need the short lead-in of the second is computed
by the scalar function), so the optimiser takes the same steps.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
from scipy.special import fresnel

from wmr_opt.planning.smoothing.constants import TUNING
from wmr_opt.planning.smoothing.corners import full_turn

_TWO_PI = 2 * math.pi


def _elementwise(f: Callable[..., float], *arrays: np.ndarray) -> np.ndarray:
    """``f`` of :mod:`math` applied element by element (the scalar code's values)."""
    shape = arrays[0].shape
    flat = [a.ravel().tolist() for a in arrays]
    return np.array(list(map(f, *flat)), dtype=float).reshape(shape)


def _remainder(a: np.ndarray, b: float) -> np.ndarray:
    """Python's float ``a % b`` element by element."""
    shape = a.shape
    return np.array([v % b for v in a.ravel().tolist()], dtype=float).reshape(shape)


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
        lay, attach = self.layout, self.attach
        signs, turns = lay.signs.tolist(), lay.turns.tolist()
        lo = 1 if attach[0] else 0
        hi = x.shape[1] - (1 if attach[1] else 0)
        cx, cy = x[:, lo:hi:2], x[:, lo + 1:hi:2]
        first, last = lo, lay.m - (1 if attach[1] else 0)
        b = x.shape[0]
        lead_in = lead_out = None
        if attach[0]:
            lead_in = (x[:, 0] + signs[0] * math.pi / 2, signs[0])
        elif self.lead is not None:
            lead_in = (np.full(b, float(self.lead[0])), float(self.lead[1]))
        if attach[1]:
            lead_out = (x[:, -1] + signs[-1] * math.pi / 2, signs[-1])
        out, retry = _batch_fixed(lay.start, lay.goal, cx, cy, signs[first:last],
                                  turns[first:last], lay.radius_m, lead_in, lead_out,
                                  lay.rate_per_m2, self.proxy)
        for k in np.nonzero(retry)[0]:  # may need the short lead-in: the scalar code
            out[k] = lay.length(x[k], attach, self.lead, self.proxy)
        return out


def _batch_fixed(start: np.ndarray, goal: np.ndarray, cx: np.ndarray, cy: np.ndarray,
                 signs: list[float], turns: list[float], radius_m: float,
                 lead_in: tuple[np.ndarray, float] | None,
                 lead_out: tuple[np.ndarray, float] | None, rate_per_m2: float,
                 proxy: bool) -> tuple[list[float], np.ndarray]:
    """Lengths of ``b`` chains (``_fixed_length`` without the adapted lead-in) [m].

    Returns the lengths (``1e6`` where the chain does not exist) and which rows the
    second pass with the short lead-in may change (rejected without a backward arc,
    with a lead-in, a finite rate and the exact length).
    """
    full = full_turn(radius_m, rate_per_m2)
    b, m = cx.shape
    sgn = np.array(signs, dtype=float)
    iterations = 0 if proxy else TUNING.chain_iterations
    r0, off0, rl, offl, sq_len, heading = _lines_fixed(start, goal, cx, cy, full, radius_m,
                                                       lead_in, lead_out)
    # per row and corner: clothoid radius, length, turn; tangency distance, offset
    geo = [np.full((b, m), g) for g in (full.radius, full.length, full.turn, full.y_centre,
                                        full.x_centre)]
    failed = np.zeros(b, dtype=bool)
    backward = np.zeros(b, dtype=bool)
    done = np.zeros(b, dtype=bool)
    state: dict[str, np.ndarray] = {}
    for _ in range(max(iterations, 1)):
        act = ~(failed | done)
        if not act.any():
            break
        rad = np.column_stack([r0, sgn * geo[3], rl])
        offs = np.column_stack([np.full(b, off0), geo[4], np.full(b, offl)])
        off = np.diff(rad, axis=1)
        d2 = sq_len - off * off
        bad = np.any(d2 <= 0.0, axis=1)
        root = np.sqrt(np.where(d2 > 0.0, d2, 1.0))
        lam = root - offs[:, :-1] - offs[:, 1:]
        bad |= np.any(lam < 0.0, axis=1)
        dirs = heading - _elementwise(math.atan2, off, root)
        sweeps = _remainder(sgn * (dirs[:, 1:] - dirs[:, :-1]), _TWO_PI)
        bad, back = _turn_checks(sweeps, turns, bad)
        failed |= act & bad
        backward |= act & back
        act &= ~bad
        if iterations == 0:
            state = {"dirs": dirs, "lam": lam, "sweeps": sweeps}
            done |= act
            break
        new = _corner_arrays(radius_m, rate_per_m2, sweeps, full, act)
        change = np.max(np.abs(new[3] - geo[3]) + np.abs(new[4] - geo[4]), axis=1,
                        initial=0.0)
        for k in range(5):
            geo[k] = np.where(act[:, None], new[k], geo[k])
        conv = act & (change <= TUNING.chain_settled_m)
        for key, val in (("dirs", dirs), ("lam", lam), ("sweeps", sweeps)):
            prev = state.get(key, val)
            state[key] = np.where(conv[:, None], val, prev)
        done |= conv
    failed |= ~done  # not converged within the iterations
    retry = failed & ~backward & (lead_in is not None) & math.isfinite(rate_per_m2) \
        & (not proxy)
    if not done.any():
        return [TUNING.failed_length_m] * b, retry
    total, ok = _totals(state, geo, full, lead_in, lead_out, proxy, b, m)
    out = np.where(done & ok, total, TUNING.failed_length_m)
    retry |= done & ~ok & (lead_in is not None) & math.isfinite(rate_per_m2) & (not proxy)
    return out.tolist(), retry


def _lines_fixed(start: np.ndarray, goal: np.ndarray, cx: np.ndarray, cy: np.ndarray,
                 full: Any, radius_m: float, lead_in: tuple[np.ndarray, float] | None,
                 lead_out: tuple[np.ndarray, float] | None
                 ) -> tuple[np.ndarray, float, np.ndarray, float, np.ndarray, np.ndarray]:
    """What the iterations do not change: the end nodes, the lines' squared lengths, headings.

    Returns the signed tangency radius and offset of the first and of the last node
    (0 for a point), the squared centre distances [m^2] and the directions [rad] between
    consecutive nodes, per row.
    """
    b, m = cx.shape
    xs = [np.full(b, float(start[0]))]
    ys = [np.full(b, float(start[1]))]
    r0 = np.zeros(b)
    off0 = 0.0
    if lead_in is not None:
        hx, hy = _elementwise(math.cos, lead_in[0]), _elementwise(math.sin, lead_in[0])
        c = lead_in[1] * full.radius
        xs, ys = [start[0] + c * -hy], [start[1] + c * hx]
        r0 = np.full(b, lead_in[1] * full.y_centre)
        off0 = full.x_centre
    xl, yl, rl, offl = np.full(b, float(goal[0])), np.full(b, float(goal[1])), np.zeros(b), 0.0
    if lead_out is not None:
        ox, oy = _elementwise(math.cos, lead_out[0]), _elementwise(math.sin, lead_out[0])
        c = lead_out[1] * radius_m
        xl, yl = goal[0] + c * -oy, goal[1] + c * ox
        rl, offl = np.full(b, lead_out[1] * full.y_centre), full.x_centre
    nx = np.column_stack(xs + [cx[:, j] for j in range(m)] + [xl])
    ny = np.column_stack(ys + [cy[:, j] for j in range(m)] + [yl])
    vx, vy = np.diff(nx, axis=1), np.diff(ny, axis=1)
    v = np.empty((b, m + 1, 2))
    v[..., 0], v[..., 1] = vx, vy
    sq_len = np.vecdot(v, v)
    heading = _elementwise(math.atan2, vy, vx)
    return r0, off0, rl, offl, sq_len, heading


def _turn_checks(sweeps: np.ndarray, turns: list[float], bad: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Rows rejected by a corner's sweep, and those of them by a backward arc first.

    As the scalar loop: the first corner off by more than 90 degrees decides (backward
    when its sweep exceeds 270 degrees); a row already rejected (lines) is not backward.
    """
    if sweeps.shape[1] == 0:
        return bad, np.zeros_like(bad)
    off = np.abs(sweeps - np.abs(np.array(turns, dtype=float))) > math.pi / 2
    any_off = np.any(off, axis=1)
    firstk = np.argmax(off, axis=1)
    back = any_off & (sweeps[np.arange(len(sweeps)), firstk] > 1.5 * math.pi) & ~bad
    return bad | any_off, back


def _corner_arrays(radius_m: float, rate_per_m2: float, sweeps: np.ndarray, full: Any,
                   act: np.ndarray) -> list[np.ndarray]:
    """``_corner_geometries`` of every row and corner (rows not ``act`` left as full)."""
    b, m = sweeps.shape
    out = [np.full((b, m), g) for g in (full.radius, full.length, full.turn, full.y_centre,
                                        full.x_centre)]
    if full.length == 0.0 or m == 0:
        return out
    sw = sweeps
    big = sw >= 2.0 * full.turn
    zero = ~big & (sw <= 0.0)
    small = ~big & ~zero & act[:, None]
    for k, val in enumerate((radius_m, 0.0, 0.0, radius_m, 0.0)):
        out[k] = np.where(zero, val, out[k])
    if not small.any():
        return out
    s = sw[small]
    peak = 1.0 / np.sqrt(rate_per_m2 * s)
    length = 1.0 / (peak * rate_per_m2)
    scale = np.sqrt(math.pi / (1.0 / (peak * length)))
    s_end, c_end = fresnel(length / scale)
    tau = length / (2.0 * peak)
    x_centre = scale * c_end - peak * _elementwise(math.sin, tau)
    y_centre = scale * s_end + peak * _elementwise(math.cos, tau)
    shift = peak - radius_m
    half = s / 2
    vals = (peak, length, tau, y_centre - shift * _elementwise(math.cos, half),
            x_centre + shift * _elementwise(math.sin, half))
    for k, val in enumerate(vals):
        out[k][small] = val
    return out


def _totals(state: dict[str, np.ndarray], geo: list[np.ndarray], full: Any,
            lead_in: tuple[np.ndarray, float] | None,
            lead_out: tuple[np.ndarray, float] | None, proxy: bool, b: int, m: int
            ) -> tuple[np.ndarray, np.ndarray]:
    """Chain lengths summed term by term in the scalar code's order, and which exist."""
    dirs, lam, sweeps = state["dirs"], state["lam"], state["sweeps"]
    ok = np.ones(b, dtype=bool)
    if proxy:  # _chain_length: the lines, then the corners' full turns, then the leads
        total = np.zeros(b)
        for j in range(m + 1):
            total = total + lam[:, j]
        turns = np.zeros(b)
        for j in range(m):
            turns = turns + (2 * full.length + full.radius
                             * np.maximum(sweeps[:, j] - 2 * full.turn, 0.0))
        total = total + turns
        for sweep in _lead_sweeps(lead_in, lead_out, dirs):
            ok &= ~(sweep < full.turn)
            total = total + (1 * full.length + full.radius
                             * np.maximum(sweep - 1 * full.turn, 0.0))
        return total, ok
    terms: list[np.ndarray] = []
    if lead_in is not None:
        sign = math.copysign(1.0, lead_in[1] * full.y_centre)
        h = _elementwise(math.atan2, _elementwise(math.sin, lead_in[0]),
                         _elementwise(math.cos, lead_in[0]))
        sweep = _remainder(sign * (dirs[:, 0] - h), _TWO_PI)
        ok &= ~(sweep < full.turn)
        terms += [full.radius * (np.maximum(sweep, full.turn) - full.turn * 1), full.length]
    for j in range(m + 1):
        if j >= 1:
            r, ln, tu = geo[0][:, j - 1], geo[1][:, j - 1], geo[2][:, j - 1]
            terms += [ln, r * (sweeps[:, j - 1] - tu * 2), ln]
        terms.append(lam[:, j])  # >= 0: a line is always a piece
    if lead_out is not None:
        sweep = _remainder(lead_out[1] * (lead_out[0] - dirs[:, -1]), _TWO_PI)
        ok &= ~(sweep < full.turn)
        terms += [np.full(b, full.length), full.radius * (sweep - full.turn * 1)]
    total = np.zeros(b)
    for t in terms:  # a piece of length <= 0 is not built: adding 0.0 changes nothing
        total = total + np.where(t > 0.0, t, 0.0)
    return total, ok


def _lead_sweeps(lead_in: tuple[np.ndarray, float] | None,
                 lead_out: tuple[np.ndarray, float] | None, dirs: np.ndarray
                 ) -> list[np.ndarray]:
    """The lead-in and lead-out sweeps of ``_chain_length`` [rad]."""
    out = []
    if lead_in is not None:
        out.append(_remainder(lead_in[1] * (dirs[:, 0] - lead_in[0]), _TWO_PI))
    if lead_out is not None:
        out.append(_remainder(lead_out[1] * (lead_out[0] - dirs[:, -1]), _TWO_PI))
    return out
