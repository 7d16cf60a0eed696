"""The linearised plant sampled at the update period, with the latency as a pure delay.

With ``L = d T + tau`` (``0 <= tau < T``), the torque applied over ``[t_k, t_{k+1})`` is
``u_{k-d-1}`` until ``t_k + tau`` and ``u_{k-d}`` after it, so (docs/equations.md §9.2)

    xi_{k+1} = Phi xi_k + Gamma_1 u_{k-d-1} + Gamma_0 u_{k-d}
    Phi = e^{A T},  Gamma_0 = int_0^{T - tau} e^{A s} ds B,
    Gamma_1 = e^{A (T - tau)} int_0^{tau} e^{A s} ds B

(the modified z-transform, exact for a held input). The augmented state
``z_k = (xi_k, u_{k-d-1}, ..., u_{k-1})`` carries the torques still in flight; both
zero-order holds are python-control ``c2d`` discretisations.
"""

from __future__ import annotations

import control as ct
import numpy as np

from wmr_opt.analysis.linearize import LinearLoop
from wmr_opt.analysis.motion import LoopTiming


def _zoh(A: np.ndarray, B: np.ndarray, length_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``(e^{A h}, int_0^h e^{A s} ds B)`` by python-control's ZOH ``c2d`` (h = 0: (I, 0))."""
    n, m = B.shape
    if length_s <= 0:
        return np.eye(n), np.zeros((n, m))
    sampled = ct.c2d(ct.ss(A, B, np.eye(n), np.zeros((n, m))), length_s, method="zoh")
    return np.asarray(sampled.A), np.asarray(sampled.B)


def delayed_plant(A: np.ndarray, B: np.ndarray, timing: LoopTiming) -> ct.StateSpace:
    """The sampled plant with the latency: input ``u_k``, output the augmented state ``z_k``.

    Parameters
    ----------
    A, B : numpy.ndarray
        Continuous-time Jacobians, (n, n) and (n, m) (SI).
    timing : LoopTiming
        Update period T and latency L [s].

    Returns
    -------
    control.StateSpace
        Discrete (``dt = T``) system of order ``n + m (d + 1)``; its output is its state
        ``(xi_k, u_{k-d-1}, ..., u_{k-1})``.
    """
    n, m = B.shape
    d, tau, T = timing.whole_periods, timing.fraction_s, timing.period_s
    phi_a, gam_a = _zoh(A, B, T - tau)
    phi_b, gam_b = _zoh(A, B, tau)
    gamma0, gamma1 = gam_a, phi_a @ gam_b
    size = n + m * (d + 1)
    Az, Bz = np.zeros((size, size)), np.zeros((size, m))
    Az[:n, :n] = phi_a @ phi_b
    Az[:n, n:n + m] = gamma1
    if d == 0:
        Bz[:n] = gamma0
    else:
        Az[:n, n + m:n + 2 * m] = gamma0
    for i in range(d):  # the history shifts by one slot
        Az[n + m * i:n + m * (i + 1), n + m * (i + 1):n + m * (i + 2)] = np.eye(m)
    Bz[n + m * d:] = np.eye(m)
    return ct.ss(Az, Bz, np.eye(size), np.zeros((size, m)), T)


def law_gain(loop: LinearLoop) -> np.ndarray:
    """The law as a static gain on the augmented state: ``u_k = [K_state, K_history] z_k``.

    Returns
    -------
    numpy.ndarray
        (m, n + m (d + 1)) [N m per SI unit].
    """
    m = loop.B.shape[1]
    d = loop.timing.whole_periods
    kh = loop.K_history
    if kh.shape[1] != m * (d + 1):  # no prediction: the law ignores the torques in flight
        kh = np.zeros((m, m * (d + 1)))
    return np.hstack([loop.K_state, kh])


def closed_loop(loop: LinearLoop) -> ct.StateSpace:
    """The sampled, delayed closed loop (python-control ``feedback``, positive: ``u = K z``).

    Returns
    -------
    control.StateSpace
        Discrete closed loop from an additive torque input [N m] to the augmented state.
    """
    plant = delayed_plant(loop.A, loop.B, loop.timing)
    gain = ct.ss([], [], [], law_gain(loop), plant.dt)
    return ct.feedback(plant, gain, sign=1)
