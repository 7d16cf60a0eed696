"""A plain nonlinear simulation of the sampled, delayed loop, to check the linear prediction.

Independent of the linearisation and of :mod:`wmr_opt.sim`: the true plant is integrated
with RK4 (steps of at most ``max_step_s``) through every frame instant ``t_k = k T`` and
every torque instant ``t_k + L``; frame k's torque ``law(q(t_k), ref(t_k))`` (or, with
prediction, ``law(q_hat(t_k + L), ref(t_k + L))`` with ``q_hat`` integrated with the nominal
model and the torques already sent) is held from ``t_k + L`` until the next one arrives.
N samples (plants, disturbances, controller parameters, initial states) run at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np

from wmr_opt.analysis.motion import LoopTiming
from wmr_opt.control.smc import REFERENCE_NAMES, control_law
from wmr_opt.errors import ConfigError
from wmr_opt.model.dynamics import rk4_step_expr
from wmr_opt.trajectory import Trajectory


@dataclass(frozen=True)
class LoopSimResult:
    """Outcome of :func:`simulate_sampled_loop`.

    Attributes
    ----------
    t_s : numpy.ndarray
        Frame instants (K,) [s].
    error_m : numpy.ndarray
        (K, N) position error ``|p - p_r|`` at the frame instants [m] (NaN after divergence).
    path_error_m : numpy.ndarray
        (K, N, 2) the position error along and across the reference heading
        (``e_t, e_n``) [m] (NaN after divergence).
    diverged : numpy.ndarray
        (N,) whether the error exceeded the bound or became non-finite.
    final_state : numpy.ndarray
        (N, 5) state at the end [m, m, rad, m/s, rad/s].
    """

    t_s: np.ndarray
    error_m: np.ndarray
    path_error_m: np.ndarray
    diverged: np.ndarray
    final_state: np.ndarray

    def window_max_error_m(self, after_s: float) -> np.ndarray:
        """(N,) largest error at or after ``after_s`` [s] (inf for a diverged sample)."""
        err = np.where(np.isfinite(self.error_m), self.error_m, np.inf)
        return np.max(err[self.t_s >= after_s], axis=0)

    def deviation_m(self, steady_path_error_m: np.ndarray) -> np.ndarray:
        """(K, N) distance of ``(e_t, e_n)`` from a steady offset (N, 2) [m] (inf: diverged)."""
        dev = np.linalg.norm(self.path_error_m - steady_path_error_m[None, :, :], axis=2)
        return np.where(np.isfinite(dev), dev, np.inf)


def reference_matrix(reference: Trajectory, t_s: float, n: int) -> np.ndarray:
    """The law's reference inputs at ``t_s`` [s], repeated for ``n`` samples: (12, n)."""
    r = reference.evaluate(np.array([t_s]))
    col = np.array([*r.x[:, 0], *r.y[:, 0], *r.phi[:3, 0],
                    1.0 if t_s >= reference.duration_s else 0.0])
    assert col.size == len(REFERENCE_NAMES)
    return np.tile(col[:, None], (1, n))


@cache
def _segment(steps: int, n: int) -> ca.Function:
    """``q(t + h)`` after ``steps`` RK4 steps of ``h / steps`` with u and d held, for n samples."""
    q, u, d, p, h = (ca.SX.sym(name, size) for name, size in
                     (("q", 5), ("u", 2), ("d", 2), ("p", 5), ("h", 1)))
    x = q
    for _ in range(steps):
        x = rk4_step_expr(x, u, (d, d, d), p, h / steps)
    return ca.Function("segment", [q, u, d, p, h], [x]).map(n)


def _rk4(q: np.ndarray, u: np.ndarray, d: np.ndarray, params: np.ndarray, length: float,
         max_step: float) -> np.ndarray:
    """Integrate (N, 5) states over ``length`` [s] with RK4 steps of at most ``max_step``."""
    if length <= 0:
        return q
    steps = max(1, math.ceil(length / max_step - 1e-9))
    out = _segment(steps, q.shape[0])(q.T, u.T, d.T, params.T, length)
    return np.array(out).T


@dataclass(frozen=True)
class LoopSimInputs:
    """The per-sample inputs of :func:`simulate_sampled_loop` (batch dimension first).

    Attributes
    ----------
    plants : numpy.ndarray
        (N, 5) true plant parameters (PARAMETER_NAMES, SI).
    disturbance_Nm : numpy.ndarray
        (N, 2) constant disturbances [N m].
    cpar : numpy.ndarray
        (N, 19) controller parameters (CONTROLLER_PARAM_NAMES).
    initial_state : numpy.ndarray
        (N, 5) state at t = 0 [m, m, rad, m/s, rad/s].
    initial_torque_Nm : numpy.ndarray
        (N, 2) torques ``u1, u2`` held until the first frame's torque arrives [N m].
    nominal : numpy.ndarray
        (5,) the predictor's model.
    """

    plants: np.ndarray
    disturbance_Nm: np.ndarray
    cpar: np.ndarray
    initial_state: np.ndarray
    initial_torque_Nm: np.ndarray
    nominal: np.ndarray


def simulate_sampled_loop(reference: Trajectory, inputs: LoopSimInputs, timing: LoopTiming,
                          duration_s: float, *, accel_estimate: str = "nominal",
                          max_step_s: float = 1e-3, error_bound_m: float = 0.5
                          ) -> LoopSimResult:
    """Simulate the camera loop of the module docstring for N samples.

    Parameters
    ----------
    reference : Trajectory
        The reference (its ``duration_s`` should exceed ``duration_s + L``).
    inputs : LoopSimInputs
        Plants, disturbances, controller parameters, initial states and torques.
    timing : LoopTiming
        Frame period T, latency L [s], and whether the law predicts over L.
    duration_s : float
        Simulated time [s].
    accel_estimate : str
        The law's acceleration estimate.
    max_step_s : float
        Largest RK4 step [s].
    error_bound_m : float
        A sample whose position error exceeds this [m] is marked diverged and frozen.

    Returns
    -------
    LoopSimResult
        Errors at the frame instants and divergence flags.
    """
    if timing.multirate:
        raise ConfigError("analysis.loopsim: simulates the law once per frame (the torque "
                          "held); the multi-rate prediction (law_period_s > 0) runs only in "
                          "the simulator's kernel")
    n = inputs.plants.shape[0]
    law = control_law(accel_estimate, True, True).map(n)
    T, L, d, tau = timing.period_s, timing.latency_s, timing.whole_periods, timing.fraction_s
    dist = inputs.disturbance_Nm
    nominal = np.tile(inputs.nominal[None, :], (n, 1))
    q = inputs.initial_state.astype(float).copy()
    u = inputs.initial_torque_Nm.astype(float).copy()
    frames = int(math.floor(duration_s / T + 1e-9)) + 1
    samples: list[np.ndarray] = []
    applied: list[np.ndarray] = []  # applied[j] = torque of frame j
    errors = np.full((frames, n), np.nan)
    path_errors = np.full((frames, n, 2), np.nan)
    diverged = np.zeros(n, bool)

    def torque_of(j: int) -> np.ndarray:
        return applied[j] if j >= 0 else inputs.initial_torque_Nm

    def law_torque(j: int) -> np.ndarray:
        q_seen, t_ref = samples[j], j * T
        if timing.predict:
            zero = np.zeros_like(dist)
            q_seen = _rk4(q_seen, torque_of(j - d - 1), zero, nominal, tau, max_step_s)
            for i in range(j - d, j):
                q_seen = _rk4(q_seen, torque_of(i), zero, nominal, T, max_step_s)
            t_ref = j * T + L
        out = law(q_seen.T, reference_matrix(reference, t_ref, n), inputs.cpar.T,
                  inputs.plants.T, dist.T)
        return np.hstack([np.array(out[0]).T, np.array(out[1]).T])

    for k in range(frames):
        r = reference.evaluate(np.array([k * T]))
        err = np.hypot(q[:, 0] - r.x[0, 0], q[:, 1] - r.y[0, 0])
        diverged |= ~np.isfinite(err) | (err > error_bound_m)
        errors[k] = np.where(diverged, np.nan, err)
        c, s = math.cos(r.phi[0, 0]), math.sin(r.phi[0, 0])
        dx, dy = q[:, 0] - r.x[0, 0], q[:, 1] - r.y[0, 0]
        along = np.stack([c * dx + s * dy, -s * dx + c * dy], axis=1)
        path_errors[k] = np.where(diverged[:, None], np.nan, along)
        samples.append(q.copy())
        if k == frames - 1:
            break
        q_next = _rk4(q, u, dist, inputs.plants, tau, max_step_s)
        if k - d >= 0:
            applied.append(np.where(diverged[:, None], u, law_torque(k - d)))
            u = applied[-1]
        q_next = _rk4(q_next, u, dist, inputs.plants, T - tau, max_step_s)
        q = np.where(diverged[:, None], q, q_next)
    return LoopSimResult(t_s=np.arange(frames) * T, error_m=errors, path_error_m=path_errors,
                         diverged=diverged, final_state=q)


def state_from_path_frame(xi: np.ndarray, reference: Trajectory, t_s: float) -> np.ndarray:
    """World states ``q`` of path-frame states ``xi`` relative to the reference at ``t_s``.

    Parameters
    ----------
    xi : numpy.ndarray
        (N, 5) path-frame states (``e_t, e_n, dphi, v, w``) [m, m, rad, m/s, rad/s].
    reference : Trajectory
        The reference.
    t_s : float
        The instant [s].

    Returns
    -------
    numpy.ndarray
        (N, 5) ``x, y, phi, v, w`` [m, m, rad, m/s, rad/s].
    """
    r = reference.evaluate(np.array([t_s]))
    phi_r = float(r.phi[0, 0])
    c, s = math.cos(phi_r), math.sin(phi_r)
    xi = np.atleast_2d(xi)
    x = r.x[0, 0] + c * xi[:, 0] - s * xi[:, 1]
    y = r.y[0, 0] + s * xi[:, 0] + c * xi[:, 1]
    return np.stack([x, y, phi_r + xi[:, 2], xi[:, 3], xi[:, 4]], axis=1)
