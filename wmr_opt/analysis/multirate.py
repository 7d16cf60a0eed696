"""The camera loop with the law at the control rate on a dead-reckoned estimate.

The simulator's C kernel, with ``predict``, does not hold each frame's torque: at every
control tick ``h`` it carries the estimate one tick with the nominal model and the torque
just applied, and re-evaluates the law on it. When frame ``e`` (exposed at tick ``e``)
arrives ``D`` ticks later, the estimate is replaced by the frame's true state carried over
those ``D`` ticks with the nominal model and the torques sent (docs/equations.md §9.2).

Linearised in the path frame, per tick (``A_h, B_h``: the plant sampled at ``h``;
``A_n, B_n``: the nominal model's):

    z    <- A_n z + B_n u_prev              (the running estimate, carried one tick)
    y_f  <- A_n y_f + B_n u_prev            (one shadow per frame in flight)
    y_f  <- xi                              (at the exposure of frame f)
    z    <- y_f                             (at its arrival)
    u    =  K z,   xi <- A_h xi + B_h u,   u_prev <- u

The tick maps repeat with the frame period ``M h``; their product over one period (the
monodromy matrix) decides stability, and scaling ``K`` by ``k`` gives the gain margins.
The steady state is the held loop's (``u* = -d``); the nominal model's drift between frames
(``b1_hat d1`` where the disturbance is not modelled) is left out of the linearisation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wmr_opt.analysis.discrete import _zoh
from wmr_opt.analysis.linearize import LinearLoop


@dataclass(frozen=True)
class TickLoop:
    """The per-tick matrices of one multi-rate loop (built once, reused for every gain).

    Attributes
    ----------
    A_h, B_h : numpy.ndarray
        The plant sampled at the tick (5, 5), (5, 2).
    A_n, B_n : numpy.ndarray
        The nominal model sampled at the tick.
    K : numpy.ndarray
        (2, 5) the law's slope.
    period_ticks, latency_ticks : int
        M and D.
    """

    A_h: np.ndarray
    B_h: np.ndarray
    A_n: np.ndarray
    B_n: np.ndarray
    K: np.ndarray
    period_ticks: int
    latency_ticks: int


def tick_loop(loop: LinearLoop, B_nominal: np.ndarray, tick_s: float) -> TickLoop:
    """The :class:`TickLoop` of a linearised loop at the tick ``tick_s`` [s]."""
    M, D = ticks(loop.timing.period_s, loop.timing.latency_s, tick_s)
    A_h, B_h = _zoh(loop.A, loop.B, tick_s)
    A_n, B_n = _zoh(loop.A, B_nominal, tick_s)
    return TickLoop(A_h, B_h, A_n, B_n, loop.K_state, M, D)


def ticks(timing_period_s: float, latency_s: float, tick_s: float) -> tuple[int, int]:
    """``(M, D)``: the frame period and the latency in ticks (rounded, as the kernel does)."""
    return max(1, int(round(timing_period_s / tick_s))), int(round(latency_s / tick_s))


def monodromy(loop: LinearLoop | TickLoop, B_nominal: np.ndarray | None = None,
              tick_s: float = 0.0, gain: float | np.ndarray = 1.0) -> np.ndarray:
    """The closed-loop map over one frame period, from the start of a frame's exposure tick.

    Parameters
    ----------
    loop : LinearLoop or TickLoop
        The linearised loop (its ``K_state`` is the law's slope; ``timing`` the camera's),
        or its prepared tick matrices.
    B_nominal : numpy.ndarray
        (5, 2) the nominal model's input Jacobian (with a LinearLoop).
    tick_s : float
        The control period h [s] (with a LinearLoop).
    gain : float or numpy.ndarray
        Factor on the law's gain: a scalar, or (2,) one per torque channel.

    Returns
    -------
    numpy.ndarray
        Square, of size ``12 + 5 F`` (``xi``, ``z``, ``u_prev``, F frame shadows). The ticks
        without an exposure or an arrival all have the same map, so the product is taken
        with matrix powers.
    """
    tl = loop if isinstance(loop, TickLoop) else tick_loop(loop, B_nominal, tick_s)
    M, D = tl.period_ticks, tl.latency_ticks
    frames = D // M + 1
    arrival_tick, arrival_slot = D % M, D // M
    carry, law, size = _tick_maps(tl, gain, frames)
    plain = law @ carry
    expose = _assign(size, _shadow(0), slice(0, 5))
    arrive = _assign(size, slice(5, 10), _shadow(arrival_slot))
    if arrival_tick == 0:
        total = law @ arrive @ expose @ carry
        total = np.linalg.matrix_power(plain, M - 1) @ total
    else:
        total = law @ expose @ carry
        total = np.linalg.matrix_power(plain, arrival_tick - 1) @ total
        total = law @ arrive @ carry @ total
        total = np.linalg.matrix_power(plain, M - 1 - arrival_tick) @ total
    # at the end of the period every shadow moves one slot older
    shift = np.eye(size)
    for f in range(frames - 1, 0, -1):
        shift[_shadow(f), :] = 0.0
        shift[_shadow(f), _shadow(f - 1)] = np.eye(5)
    return shift @ total


def _shadow(f: int) -> slice:
    """The rows of frame shadow ``f`` (``f`` frame periods old) in the loop's state."""
    return slice(12 + 5 * f, 17 + 5 * f)


def _tick_maps(tl: TickLoop, gain: float | np.ndarray, frames: int
               ) -> tuple[np.ndarray, np.ndarray, int]:
    """``(carry, law, size)``: the estimate and shadows carried one tick; the law and plant."""
    A_h, B_h, A_n, B_n = tl.A_h, tl.B_h, tl.A_n, tl.B_n
    K = np.diag(np.broadcast_to(np.asarray(gain, float), (2,))) @ tl.K
    size = 12 + 5 * frames
    xi, z, up = slice(0, 5), slice(5, 10), slice(10, 12)
    carry = np.zeros((size, size))
    carry[xi, xi] = np.eye(5)
    carry[up, up] = np.eye(2)
    for s in [z] + [_shadow(f) for f in range(frames)]:
        carry[s, s] = A_n
        carry[s, up] = B_n
    law = np.eye(size)  # u = K z, then xi <- A_h xi + B_h u, u_prev <- u
    law[xi, xi] = A_h
    law[xi, z] = B_h @ K
    law[up, :] = 0.0
    law[up, z] = K
    return carry, law, size


def _assign(size: int, target: slice, source: slice) -> np.ndarray:
    """The map that copies ``source`` into ``target`` and keeps everything else."""
    m = np.eye(size)
    m[target, :] = 0.0
    m[target, source] = np.eye(target.stop - target.start)
    return m


def radius(loop: LinearLoop | TickLoop, B_nominal: np.ndarray | None = None,
           tick_s: float = 0.0, gain: float | np.ndarray = 1.0) -> float:
    """Largest modulus of the monodromy's eigenvalues (< 1: stable)."""
    return float(np.max(np.abs(np.linalg.eigvals(monodromy(loop, B_nominal, tick_s, gain)))))


def frame_poles(loop: LinearLoop, B_nominal: np.ndarray, tick_s: float) -> np.ndarray:
    """Eigenvalues of the monodromy, by decreasing modulus (poles per frame period)."""
    ev = np.linalg.eigvals(monodromy(loop, B_nominal, tick_s))
    return ev[np.argsort(-np.abs(ev), kind="stable")]


def gain_margin(loop: LinearLoop, B_nominal: np.ndarray, tick_s: float,
                channel: int | None, limit: float = 100.0) -> float:
    """Upper gain margin of one torque channel (``None``: both), from the monodromy.

    Returns
    -------
    float
        0 if unstable, inf if none up to ``limit``; scanned then bisected to 1e-3 relative.
    """
    tl = tick_loop(loop, B_nominal, tick_s)

    def factor(k: float) -> np.ndarray:
        g = np.ones(2)
        if channel is None:
            g[:] = k
        else:
            g[channel] = k
        return g

    if radius(tl) >= 1.0:
        return 0.0
    lo = 1.0
    for k in np.geomspace(1.0, limit, 41)[1:]:
        if radius(tl, gain=factor(float(k))) >= 1.0:
            hi = float(k)
            while abs(math.log(hi / lo)) > 1e-3:
                mid = math.sqrt(lo * hi)
                lo, hi = (mid, hi) if radius(tl, gain=factor(mid)) < 1.0 else (lo, mid)
            return lo
        lo = float(k)
    return math.inf
