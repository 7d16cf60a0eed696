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

import numpy as np

from wmr_opt.analysis.discrete import _zoh
from wmr_opt.analysis.linearize import LinearLoop


def ticks(timing_period_s: float, latency_s: float, tick_s: float) -> tuple[int, int]:
    """``(M, D)``: the frame period and the latency in ticks (rounded, as the kernel does)."""
    return max(1, int(round(timing_period_s / tick_s))), int(round(latency_s / tick_s))


def monodromy(loop: LinearLoop, B_nominal: np.ndarray, tick_s: float,
              gain: float | np.ndarray = 1.0) -> np.ndarray:
    """The closed-loop map over one frame period, from the start of a frame's exposure tick.

    Parameters
    ----------
    loop : LinearLoop
        The linearised loop (its ``K_state`` is the law's slope; ``timing`` the camera's).
    B_nominal : numpy.ndarray
        (5, 2) the nominal model's input Jacobian.
    tick_s : float
        The control period h [s].
    gain : float or numpy.ndarray
        Factor on the law's gain: a scalar, or (2,) one per torque channel.

    Returns
    -------
    numpy.ndarray
        Square, of size ``12 + 5 F`` (``xi``, ``z``, ``u_prev``, F frame shadows).
    """
    M, D = ticks(loop.timing.period_s, loop.timing.latency_s, tick_s)
    frames = D // M + 1
    A_h, B_h = _zoh(loop.A, loop.B, tick_s)
    A_n, B_n = _zoh(loop.A, B_nominal, tick_s)
    K = np.diag(np.broadcast_to(np.asarray(gain, float), (2,))) @ loop.K_state
    size = 12 + 5 * frames
    xi, z, up = slice(0, 5), slice(5, 10), slice(10, 12)

    def shadow(f: int) -> slice:
        return slice(12 + 5 * f, 17 + 5 * f)

    total = np.eye(size)
    for j in range(M):
        step = np.zeros((size, size))  # carry z and the shadows one tick
        step[xi, xi] = np.eye(5)
        step[up, up] = np.eye(2)
        for s in [z] + [shadow(f) for f in range(frames)]:
            step[s, s] = A_n
            step[s, up] = B_n
        if j == 0:  # this period's frame is exposed (shadow slot 0 after the shift)
            step = _assign(size, shadow(0), xi) @ step
        # arrivals: the frame exposed D ticks ago, i.e. (j - D) % M == 0, in slot (D - j) / M
        if (j - D) % M == 0:
            step = _assign(size, z, shadow((D - j) // M)) @ step
        law = np.eye(size)  # u = K z, then xi <- A_h xi + B_h u, u_prev <- u
        law[xi, xi] = A_h
        law[xi, z] = B_h @ K
        law[up, :] = 0.0
        law[up, z] = K
        total = law @ step @ total
    # at the end of the period every shadow moves one slot older
    shift = np.eye(size)
    for f in range(frames - 1, 0, -1):
        shift[shadow(f), :] = 0.0
        shift[shadow(f), shadow(f - 1)] = np.eye(5)
    if frames > 1:
        shift[shadow(0), :] = 0.0
        shift[shadow(0), shadow(0)] = np.eye(5)  # overwritten at the next exposure
    return shift @ total


def _assign(size: int, target: slice, source: slice) -> np.ndarray:
    """The map that copies ``source`` into ``target`` and keeps everything else."""
    m = np.eye(size)
    m[target, :] = 0.0
    m[target, source] = np.eye(target.stop - target.start)
    return m


def radius(loop: LinearLoop, B_nominal: np.ndarray, tick_s: float,
           gain: float | np.ndarray = 1.0) -> float:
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
        0 if unstable, inf if none up to ``limit``; scanned then bisected to 1e-4 relative.
    """
    def factor(k: float) -> np.ndarray:
        g = np.ones(2)
        if channel is None:
            g[:] = k
        else:
            g[channel] = k
        return g

    if radius(loop, B_nominal, tick_s) >= 1.0:
        return 0.0
    lo = 1.0
    for k in np.geomspace(1.0, limit, 61)[1:]:
        if radius(loop, B_nominal, tick_s, factor(float(k))) >= 1.0:
            hi = float(k)
            while abs(math.log(hi / lo)) > 1e-4:
                mid = math.sqrt(lo * hi)
                lo, hi = (mid, hi) if radius(loop, B_nominal, tick_s,
                                             factor(mid)) < 1.0 else (lo, mid)
            return lo
        lo = float(k)
    return math.inf
