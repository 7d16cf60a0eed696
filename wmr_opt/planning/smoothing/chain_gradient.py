"""The exact gradient of a tangent chain's length: complex-step differentiation.

SLSQP places the circles of the tangent-circle repair by minimising the chain length
(:meth:`~.tangent_circles._CircleLayout.length`). A forward-difference gradient of it
is noisy (the exact length comes out of a fixed-point iteration converged to 1e-13),
so the line search spends many evaluations per iteration. Here every variable ``k``
is perturbed by ``i h`` (``h`` = ``TUNING.complex_step``) and the chain is computed in complex
arithmetic by the operations of :mod:`~.chain_batch` (one row per variable):
``Im(length) / h`` is the derivative, exact to rounding since nothing is subtracted
(complex-step differentiation). The real parts are those of the point itself, so
every branch (a clothoid's small or full turn, a piece of zero length) is the same
in every row; the fixed-point iteration runs until the derivatives settle as well,
which is the implicit derivative of the converged chain.

Non-analytic operations are replaced by their first-order complex extensions:
``atan2`` (:func:`_atan2`), the remainder (:func:`_mod`), the Fresnel integrals
(:func:`_fresnel`) and ``max(a, 0)`` by the branch of the real part. Where the chain
does not exist at the point, or it needs the short lead-in of the second pass
(:func:`~.chain_length.chain_length`), :func:`chain_gradient` returns ``None`` and the
caller takes a finite difference.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.special import fresnel

from wmr_opt.planning.smoothing.constants import TUNING
from wmr_opt.planning.smoothing.corners import full_turn

_TWO_PI = 2 * math.pi


def _atan2(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``atan2(y, x)`` to first order in the imaginary parts [rad]."""
    yr, xr = y.real, x.real
    return np.arctan2(yr, xr) + 1j * (xr * y.imag - yr * x.imag) / (xr * xr + yr * yr)


def _mod(a: np.ndarray, b: float) -> np.ndarray:
    """``a % b`` of the real part; the imaginary part kept (the derivative is 1)."""
    return np.mod(a.real, b) + 1j * a.imag


def _fresnel(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fresnel ``S`` and ``C`` to first order in the imaginary part."""
    s, c = fresnel(z.real)
    arg = 0.5 * math.pi * z.real * z.real
    return s + 1j * z.imag * np.sin(arg), c + 1j * z.imag * np.cos(arg)


def _positive(a: np.ndarray) -> np.ndarray:
    """``max(a, 0)`` by the branch of the real part."""
    return np.where(a.real > 0.0, a, 0.0)


def chain_gradient(layout: Any, x: np.ndarray, attach: tuple[bool, bool],
                   lead: tuple[float, float] | None, proxy: bool) -> np.ndarray | None:
    """Gradient of ``layout.length(x, attach, lead, proxy)`` by complex steps [m / var].

    Parameters
    ----------
    layout : _CircleLayout
        The circle layout (:class:`~.tangent_circles._CircleLayout`).
    x : numpy.ndarray
        The variables (centres [m], attached circles' angles [rad]).
    attach : tuple of bool
        Whether the first (last) circle passes through the start (goal).
    lead : tuple of float or None
        ``(heading_rad, sign)`` of the lead-in, if any.
    proxy : bool
        The proxy length instead of the exact one.

    Returns
    -------
    numpy.ndarray or None
        ``d length / d x`` (``m`` per variable unit); ``None`` where the chain does not
        exist at ``x`` or needs the short lead-in (take a finite difference there).
    """
    x = np.asarray(x, dtype=float)
    n = len(x)
    if n == 0:
        return np.zeros(0)
    z = x[None, :] + 1j * TUNING.complex_step * np.eye(n)
    signs, turns = layout.signs.tolist(), layout.turns.tolist()
    lo = 1 if attach[0] else 0
    hi = n - (1 if attach[1] else 0)
    first, last = lo, layout.m - (1 if attach[1] else 0)
    lead_in = lead_out = None
    if attach[0]:
        lead_in = (z[:, 0] + signs[0] * math.pi / 2, signs[0])
    elif lead is not None:
        lead_in = (np.full(n, float(lead[0]), dtype=complex), float(lead[1]))
    if attach[1]:
        lead_out = (z[:, -1] + signs[-1] * math.pi / 2, signs[-1])
    total = _complex_chain(layout, z[:, lo:hi:2], z[:, lo + 1:hi:2], signs[first:last],
                           turns[first:last], lead_in, lead_out, proxy)
    return None if total is None else total.imag / TUNING.complex_step


def _complex_chain(layout: Any, cx: np.ndarray, cy: np.ndarray, signs: list[float],
                   turns: list[float], lead_in: tuple[np.ndarray, float] | None,
                   lead_out: tuple[np.ndarray, float] | None, proxy: bool
                   ) -> np.ndarray | None:
    """The chain length of every row in complex arithmetic (``None``: not the plain chain)."""
    radius_m, rate = layout.radius_m, layout.rate_per_m2
    full = full_turn(radius_m, rate)
    b, m = cx.shape
    sgn = np.array(signs, dtype=float)
    r0, off0, rl, offl, sq_len, heading = _complex_lines(layout, cx, cy, full, lead_in,
                                                         lead_out)
    geo = [np.full((b, m), g, dtype=complex) for g in (full.radius, full.length, full.turn,
                                                       full.y_centre, full.x_centre)]
    for _ in range(1 if proxy else TUNING.chain_iterations):
        rad = np.column_stack([r0, sgn * geo[3], rl])
        offs = np.column_stack([np.full(b, off0), geo[4], np.full(b, offl)])
        off = np.diff(rad, axis=1)
        d2 = sq_len - off * off
        if np.any(d2[0].real <= 0.0):
            return None
        root = np.sqrt(d2)
        lam = root - offs[:, :-1] - offs[:, 1:]
        if np.any(lam[0].real < 0.0):
            return None
        dirs = heading - _atan2(off, root)
        sweeps = _mod(sgn * (dirs[:, 1:] - dirs[:, :-1]), _TWO_PI)
        if m and np.any(np.abs(sweeps[0].real - np.abs(turns)) > math.pi / 2):
            return None
        if proxy:
            return _complex_totals(dirs, lam, sweeps, geo, full, lead_in, lead_out, True)
        new = _complex_corners(radius_m, rate, sweeps, full)
        change = np.max(np.abs(new[3][0].real - geo[3][0].real)
                        + np.abs(new[4][0].real - geo[4][0].real), initial=0.0)
        slope = np.max(np.abs(new[3].imag - geo[3].imag) + np.abs(new[4].imag - geo[4].imag),
                       initial=0.0) / TUNING.complex_step
        geo = new
        if change <= TUNING.chain_settled_m and slope <= TUNING.gradient_settled:
            return _complex_totals(dirs, lam, sweeps, geo, full, lead_in, lead_out, False)
        if change > TUNING.chain_settled_m and _ == TUNING.chain_iterations - 1:
            return None
    return _complex_totals(dirs, lam, sweeps, geo, full, lead_in, lead_out, False)


def _complex_lines(layout: Any, cx: np.ndarray, cy: np.ndarray, full: Any,
                   lead_in: tuple[np.ndarray, float] | None,
                   lead_out: tuple[np.ndarray, float] | None
                   ) -> tuple[np.ndarray, float, np.ndarray, float, np.ndarray, np.ndarray]:
    """End nodes, squared centre distances and headings (``chain_batch._lines_fixed``)."""
    start, goal, radius_m = layout.start, layout.goal, layout.radius_m
    b, m = cx.shape
    xs, ys = np.full(b, float(start[0]), dtype=complex), np.full(b, float(start[1]),
                                                                 dtype=complex)
    r0, off0 = np.zeros(b), 0.0
    if lead_in is not None:
        c = lead_in[1] * full.radius
        xs, ys = start[0] - c * np.sin(lead_in[0]), start[1] + c * np.cos(lead_in[0])
        r0, off0 = np.full(b, lead_in[1] * full.y_centre), full.x_centre
    xl, yl = np.full(b, float(goal[0]), dtype=complex), np.full(b, float(goal[1]),
                                                                dtype=complex)
    rl, offl = np.zeros(b), 0.0
    if lead_out is not None:
        c = lead_out[1] * radius_m
        xl, yl = goal[0] - c * np.sin(lead_out[0]), goal[1] + c * np.cos(lead_out[0])
        rl, offl = np.full(b, lead_out[1] * full.y_centre), full.x_centre
    nx = np.column_stack([xs] + [cx[:, j] for j in range(m)] + [xl])
    ny = np.column_stack([ys] + [cy[:, j] for j in range(m)] + [yl])
    vx, vy = np.diff(nx, axis=1), np.diff(ny, axis=1)
    return r0, off0, rl, offl, vx * vx + vy * vy, _atan2(vy, vx)


def _complex_corners(radius_m: float, rate_per_m2: float, sweeps: np.ndarray, full: Any
                     ) -> list[np.ndarray]:
    """``chain_batch._corner_arrays`` in complex arithmetic (branches of the real parts)."""
    b, m = sweeps.shape
    out = [np.full((b, m), g, dtype=complex)
           for g in (full.radius, full.length, full.turn, full.y_centre, full.x_centre)]
    if full.length == 0.0 or m == 0:
        return out
    big = sweeps.real >= 2.0 * full.turn
    zero = ~big & (sweeps.real <= 0.0)
    small = ~big & ~zero
    for k, val in enumerate((radius_m, 0.0, 0.0, radius_m, 0.0)):
        out[k] = np.where(zero, val, out[k])
    if not small.any():
        return out
    s = sweeps[small]
    peak = 1.0 / np.sqrt(rate_per_m2 * s)
    length = 1.0 / (peak * rate_per_m2)
    scale = np.sqrt(math.pi / (1.0 / (peak * length)))
    s_end, c_end = _fresnel(length / scale)
    tau = length / (2.0 * peak)
    shift = peak - radius_m
    vals = (peak, length, tau,
            scale * s_end + peak * np.cos(tau) - shift * np.cos(s / 2),
            scale * c_end - peak * np.sin(tau) + shift * np.sin(s / 2))
    for k, val in enumerate(vals):
        out[k][small] = val
    return out


def _complex_totals(dirs: np.ndarray, lam: np.ndarray, sweeps: np.ndarray,
                    geo: list[np.ndarray], full: Any,
                    lead_in: tuple[np.ndarray, float] | None,
                    lead_out: tuple[np.ndarray, float] | None, proxy: bool
                    ) -> np.ndarray | None:
    """Chain lengths (``chain_batch._totals``); ``None`` where a lead turn is too short."""
    m = sweeps.shape[1]
    total = np.sum(lam, axis=1)
    if proxy:
        total = total + np.sum(2 * full.length + full.radius
                               * _positive(sweeps - 2 * full.turn), axis=1)
    else:
        pieces = (geo[1], geo[0] * (sweeps - 2 * geo[2]), geo[1])
        total = total + sum(np.sum(_positive(p), axis=1) for p in pieces) if m else total
    leads = []
    if lead_in is not None:
        leads.append(_mod(lead_in[1] * (dirs[:, 0] - lead_in[0]), _TWO_PI))
    if lead_out is not None:
        leads.append(_mod(lead_out[1] * (lead_out[0] - dirs[:, -1]), _TWO_PI))
    for sweep in leads:
        if sweep[0].real < full.turn:
            return None
        total = total + (full.length + full.radius * _positive(sweep - full.turn))
    return total


class LengthGradient:
    """The gradient callable of one SLSQP run: complex steps, else a forward difference.

    Parameters
    ----------
    layout : _CircleLayout
        The circle layout.
    batch : callable
        The map of the finite difference's points where :func:`chain_gradient` gives
        ``None`` (``batch(func, points)``, e.g. :class:`~.chain_batch.BatchLengths`).

    Notes
    -----
    A complex-step gradient is charged like the batched forward difference it replaces
    (:func:`~.budget.batch_cost` of the variables: measured about as long), the
    fallback one scalar evaluation more.
    """

    def __init__(self, layout: Any, batch: Any) -> None:
        self.layout = layout
        self.batch = batch

    def __call__(self, x: np.ndarray, attach: tuple[bool, bool],
                 lead: tuple[float, float] | None, proxy: bool
                 ) -> tuple[np.ndarray, float]:
        """The gradient at ``x`` [m per variable unit] and its cost [evaluations]."""
        from wmr_opt.planning.smoothing.budget import batch_cost

        x = np.asarray(x, dtype=float)
        grad = chain_gradient(self.layout, x, attach, lead, proxy)
        if grad is not None and np.all(np.isfinite(grad)):
            return grad, batch_cost(len(x))
        # scipy's forward difference: h = sqrt(eps) * sign(x) * max(1, |x|)
        sign = np.where(x >= 0.0, 1.0, -1.0)
        h = math.sqrt(np.finfo(float).eps) * sign * np.maximum(1.0, np.abs(x))
        h = (x + h) - x
        points = x[None, :] + np.diag(h)
        f0 = self.layout.length(x, attach, lead, proxy)
        values = np.array([float(np.ravel(v)[0]) for v in self.batch(
            lambda p: self.layout.length(p, attach, lead, proxy), list(points))])
        return (values - f0) / h, 1.0 + batch_cost(len(x))
