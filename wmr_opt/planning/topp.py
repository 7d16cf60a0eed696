"""Minimum-time speed profile along a path under speed, acceleration and wheel limits.

The convex formulation of Verscheure et al. (2009), "Time-optimal path tracking for
robots: a convex optimization approach", IEEE TAC 54(10). On a uniform arc-length grid
``s_0 = 0 < ... < s_N = L`` (``N = grid_points - 1``) the variables are ``b_k = s'^2``
at the nodes and ``a_k = s''`` on each interval (constant there, so ``b`` is linear in
``s`` and ``b_{k+1} - b_k = 2 a_k ds``: the motion on an interval is exactly one of
constant acceleration). The travel time of an interval is ``2 ds / (sqrt(b_k) +
sqrt(b_{k+1}))``; with ``c_k <= sqrt(b_k)`` (a second-order cone) the objective
``sum 2 ds / (c_k + c_{k+1})`` is convex. Constraints:

* ``b_0 = b_N = 0`` (rest to rest), ``b >= 0``;
* ``b_k <= max_speed^2``, ``b_k <= max_lateral_accel / |kappa_k|`` and the wheel-speed
  bound ``b_k <= (omega_max / max|1 +- b_h kappa_k|/r)^2`` over every plant;
* ``|a_k| <= max_accel``;
* the wheel torques of :mod:`wmr_opt.planning.topp_model` (affine in ``(a, b)``) at both
  ends of each interval, for every plant, within ``(1 - reserve) limit`` with the plant's
  disturbance counted against the limit;
* optionally the jerk: the tangential jerk ``da/dt`` is not convex in ``(a, b)``; it is
  bounded by ``|a_k - a_{k-1}| <= J (T_{k-1} + T_k) / 2`` (and ``|a_0|``, ``|a_{N-1}|``
  against rest) with interval times ``T_k = 2 ds / (sqrt(B_k) + sqrt(B_{k+1}))``
  computed from an upper bound ``B >= b`` that is imposed too. ``B`` starts as the
  profile without jerk bound (the pointwise largest feasible profile) and is replaced by
  each new solution (sequential convex programming: every iterate is feasible for the
  next problem, so the time never increases). Since ``b <= B`` the true interval times
  are at least ``T_k`` and the discrete jerk is at most ``J``.

The solver is Clarabel through cvxpy (an interior-point conic solver).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field, fields

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from wmr_opt.errors import ConfigError
from wmr_opt.model.params import PlantBatch
from wmr_opt.planning.topp_model import (
    path_curvature,
    torque_rows,
    wheel_speed_factor,
)
from wmr_opt.trajectory import ArcLengthPath

logger = logging.getLogger(__name__)

#: Relative slack under which a limit counts as binding.
BINDING_TOLERANCE = 1e-3
#: Number of sequential convex solves for the jerk bound (after the unbounded one).
JERK_ITERATIONS = 3


@dataclass(frozen=True)
class TimingLimits:
    """Limits of the speed profile (SI units); the defaults suit the paper's robot.

    Parameters
    ----------
    max_speed_mps : float
        Path speed [m/s] (the paper's robot runs at 0.1 m/s).
    max_accel_mps2 : float
        Tangential acceleration [m/s^2].
    max_lateral_accel_mps2 : float
        Lateral (centripetal) acceleration ``kappa v^2`` [m/s^2].
    wheel_speed_limit_radps : float
        Speed of each wheel [rad/s].
    wheel_torque_limit_Nm : float
        Torque of each wheel [N m].
    torque_reserve : float
        Fraction of the torque limit kept for the sliding-mode switching terms, in [0, 1).
    max_jerk_mps3 : float
        Tangential jerk [m/s^3]; 0 for no jerk bound.
    """

    max_speed_mps: float = 0.1
    max_accel_mps2: float = 0.05
    max_lateral_accel_mps2: float = 0.1
    wheel_speed_limit_radps: float = 5.0
    wheel_torque_limit_Nm: float = 20.0
    torque_reserve: float = 0.3
    max_jerk_mps3: float = 0.1

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise ConfigError(f"{f.name}: expected a finite number, got {value!r}")
            if f.name == "torque_reserve":
                ok, what = 0.0 <= value < 1.0, "in [0, 1)"
            elif f.name == "max_jerk_mps3":
                ok, what = value >= 0.0, ">= 0 (0 = no jerk bound)"
            else:
                ok, what = value > 0.0, "> 0"
            if not ok:
                raise ConfigError(f"{f.name}: expected a value {what}, got {value!r}")
            object.__setattr__(self, f.name, float(value))

    @property
    def usable_torque_Nm(self) -> float:
        """``(1 - torque_reserve) * wheel_torque_limit_Nm`` [N m]."""
        return (1.0 - self.torque_reserve) * self.wheel_torque_limit_Nm


@dataclass(frozen=True)
class GridSolution:
    """The discrete optimum on the arc-length grid.

    Attributes
    ----------
    s_m : numpy.ndarray
        Nodes [m], shape ``(n,)``.
    b : numpy.ndarray
        ``s'^2`` at the nodes [m^2/s^2], shape ``(n,)``.
    a : numpy.ndarray
        ``s''`` on the intervals [m/s^2], shape ``(n - 1,)``.
    duration_s : float
        Travel time of the discrete profile [s].
    solve_s : float
        Wall time of the solver calls (including cvxpy's compilation) [s].
    iterations : int
        Number of convex solves.
    binding : dict
        Limit name to a list of ``[s_start, s_end]`` arc-length intervals [m] where it binds.
    """

    s_m: np.ndarray
    b: np.ndarray
    a: np.ndarray
    duration_s: float
    solve_s: float
    iterations: int
    binding: dict[str, list[list[float]]] = field(default_factory=dict)


@dataclass(frozen=True)
class _Problem:
    """Grid data shared by the solves."""

    ds: float
    ub: np.ndarray  # upper bound of b at the nodes
    ub_name: np.ndarray  # which limit gives it (index into _UB_NAMES)
    torque_a: sp.csr_matrix  # rows acting on a
    torque_b: sp.csr_matrix  # rows acting on b
    torque_lo: np.ndarray
    torque_hi: np.ndarray


_UB_NAMES = ("speed", "lateral_accel", "wheel_speed")


def _node_bounds(kappa: np.ndarray, plants: PlantBatch, limits: TimingLimits
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Upper bounds of ``b`` at the nodes and the index of the limit giving each."""
    n = kappa.size
    with np.errstate(divide="ignore"):
        lateral = np.where(np.abs(kappa) > 0, limits.max_lateral_accel_mps2 / np.abs(kappa),
                           np.inf)
    wheel = (limits.wheel_speed_limit_radps / wheel_speed_factor(kappa, plants)) ** 2
    stack = np.stack([np.full(n, limits.max_speed_mps**2), lateral, wheel])
    return stack.min(axis=0), stack.argmin(axis=0)


def _torque_matrices(kappa: np.ndarray, dkappa: np.ndarray, plants: PlantBatch,
                     limits: TimingLimits) -> tuple[sp.csr_matrix, sp.csr_matrix,
                                                    np.ndarray, np.ndarray]:
    """Sparse rows ``lo <= A a + B b <= hi``: every kept plant, wheel and interval end."""
    rows = torque_rows(plants, limits.usable_torque_Nm)
    if np.any(rows.hi < 0) or np.any(rows.lo > 0):
        need = float(np.max(np.abs(plants.disturbance_Nm).sum(axis=1)) / 2)
        raise ConfigError(
            f"wheel_torque_limit_Nm: the usable torque (1 - torque_reserve) x limit = "
            f"{limits.usable_torque_Nm:.4g} N m is below the disturbance bound {need:.4g} N m "
            f"the wheels must hold at rest; raise wheel_torque_limit_Nm or lower "
            f"torque_reserve or the disturbance bound")
    ca, cb = rows.coefficients(kappa, dkappa)  # (G, 2, n)
    n = kappa.size
    m = n - 1
    blocks_a, blocks_b, lo, hi = [], [], [], []
    eye_lo = sp.eye(m, n, k=0, format="csr")
    eye_hi = sp.eye(m, n, k=1, format="csr")
    for g in range(ca.shape[0]):
        for w in range(2):
            for end, sel in ((slice(0, m), eye_lo), (slice(1, n), eye_hi)):
                blocks_a.append(sp.diags(ca[g, w, end]))
                blocks_b.append(sp.diags(cb[g, w, end]) @ sel)
                lo.append(np.full(m, rows.lo[g, w]))
                hi.append(np.full(m, rows.hi[g, w]))
    return (sp.vstack(blocks_a, format="csr"), sp.vstack(blocks_b, format="csr"),
            np.concatenate(lo), np.concatenate(hi))


def _setup(path: ArcLengthPath, plants: PlantBatch, limits: TimingLimits,
           grid_points: int) -> tuple[np.ndarray, _Problem]:
    s = np.linspace(0.0, path.length_m, grid_points)
    kappa, dkappa = path_curvature(path, s)
    ub, ub_name = _node_bounds(kappa, plants, limits)
    ta, tb, lo, hi = _torque_matrices(kappa, dkappa, plants, limits)
    return s, _Problem(float(s[1] - s[0]), ub, ub_name, ta, tb, lo, hi)


def _solve_once(prob: _Problem, limits: TimingLimits, upper: np.ndarray | None
                ) -> tuple[np.ndarray, np.ndarray]:
    """One conic solve; ``upper`` (a previous solution) switches the jerk rows on."""
    n = prob.ub.size
    b, a, c = cp.Variable(n), cp.Variable(n - 1), cp.Variable(n)
    ub = prob.ub if upper is None else np.minimum(prob.ub, upper)
    cons = [b[0] == 0, b[-1] == 0, b >= 0, b <= ub, c >= 0, c <= cp.sqrt(b),
            b[1:] - b[:-1] == 2.0 * prob.ds * a,
            cp.abs(a) <= limits.max_accel_mps2]
    torque = prob.torque_a @ a + prob.torque_b @ b
    cons += [torque <= prob.torque_hi, torque >= prob.torque_lo]
    if upper is not None:
        root = np.sqrt(np.maximum(upper, 0.0))
        interval_t = 2.0 * prob.ds / np.maximum(root[:-1] + root[1:], 1e-300)
        allow = limits.max_jerk_mps3 * interval_t
        cons += [cp.abs(a[1:] - a[:-1]) <= 0.5 * (allow[:-1] + allow[1:]),
                 cp.abs(a[0]) <= 0.5 * allow[0], cp.abs(a[-1]) <= 0.5 * allow[-1]]
    objective = cp.Minimize(cp.sum(2.0 * prob.ds * cp.inv_pos(c[:-1] + c[1:])))
    problem = cp.Problem(objective, cons)
    try:
        problem.solve(solver=cp.CLARABEL)
    except cp.SolverError as exc:
        raise ConfigError(f"timing: the conic solver failed on the speed-profile problem "
                          f"({exc}); check the limits") from exc
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or b.value is None:
        raise ConfigError(f"timing: the speed-profile problem is {problem.status}; "
                          "check the limits (max_speed_mps, max_accel_mps2, ...)")
    bv = np.clip(np.asarray(b.value, dtype=float), 0.0, None)
    bv[0] = bv[-1] = 0.0
    bv = np.minimum(bv, ub)
    return bv, np.diff(bv) / (2.0 * prob.ds)


def grid_duration(s_m: np.ndarray, b: np.ndarray) -> float:
    """Travel time ``sum 2 ds / (sqrt(b_k) + sqrt(b_k+1))`` of a grid profile [s]."""
    root = np.sqrt(np.maximum(b, 0.0))
    return float(np.sum(2.0 * np.diff(s_m) / (root[:-1] + root[1:])))


def solve_grid(path: ArcLengthPath, plants: PlantBatch, limits: TimingLimits,
               grid_points: int = 500) -> GridSolution:
    """Minimum-time rest-to-rest profile on a uniform arc-length grid.

    Parameters
    ----------
    path : ArcLengthPath
        The path [m].
    plants : PlantBatch
        Plants whose wheel torques must stay within the limit (one for the nominal plant,
        the 64 vertices of the uncertainty box for the robust profile).
    limits : TimingLimits
        The limits.
    grid_points : int
        Number of nodes, >= 3.

    Returns
    -------
    GridSolution
        The discrete profile, its time and where each limit binds.

    Raises
    ------
    ConfigError
        For a bad grid, a torque limit below the disturbance bound, or a solver failure.
    """
    if isinstance(grid_points, bool) or not isinstance(grid_points, int) or grid_points < 3:
        raise ConfigError(f"grid_points: expected an integer >= 3, got {grid_points!r}")
    if not path.length_m > 0:
        raise ConfigError("timing: the path has zero length; nothing to time")
    s, prob = _setup(path, plants, limits, grid_points)
    t0 = time.perf_counter()
    b, a = _solve_once(prob, limits, None)
    iterations = 1
    if limits.max_jerk_mps3 > 0:
        for _ in range(JERK_ITERATIONS):
            b, a = _solve_once(prob, limits, b)
            iterations += 1
    solve_s = time.perf_counter() - t0
    logger.info("speed profile: %d nodes, %d solves in %.3f s", grid_points, iterations,
                solve_s)
    binding = binding_intervals(s, b, a, prob, limits)
    return GridSolution(s, b, a, grid_duration(s, b), solve_s, iterations, binding)


def _intervals(s_m: np.ndarray, active: np.ndarray) -> list[list[float]]:
    """Merge active intervals ``[s_k, s_k+1]`` into ``[start, end]`` ranges [m]."""
    out: list[list[float]] = []
    for k in np.flatnonzero(active):
        lo, hi = float(s_m[k]), float(s_m[k + 1])
        if out and abs(out[-1][1] - lo) < 1e-12:
            out[-1][1] = hi
        else:
            out.append([lo, hi])
    return out


def binding_intervals(s_m: np.ndarray, b: np.ndarray, a: np.ndarray, prob: _Problem,
                      limits: TimingLimits) -> dict[str, list[list[float]]]:
    """Arc-length ranges [m] where each limit is within :data:`BINDING_TOLERANCE`."""
    tol = BINDING_TOLERANCE
    node = b >= (1.0 - tol) * prob.ub
    out: dict[str, list[list[float]]] = {}
    for idx, name in enumerate(_UB_NAMES):
        hit = node & (prob.ub_name == idx) & (b > 0)
        out[name] = _intervals(s_m, hit[:-1] | hit[1:])
    out["tangential_accel"] = _intervals(s_m, np.abs(a) >= (1.0 - tol) * limits.max_accel_mps2)
    torque = prob.torque_a @ a + prob.torque_b @ b
    span = limits.usable_torque_Nm
    near = (torque >= prob.torque_hi - tol * span) | (torque <= prob.torque_lo + tol * span)
    out["wheel_torque"] = _intervals(s_m, near.reshape(-1, a.size).any(axis=0))
    return out
