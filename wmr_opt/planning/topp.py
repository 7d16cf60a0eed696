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
* the speed ``sigma_k^2 b_k <= max_speed^2``, the lateral acceleration
  ``|sigma_k k_k| b_k <= max_lateral_accel`` and the wheel-speed bound
  ``b_k <= (omega_max / max|sigma_k +- b_h k_k|/r)^2`` over every plant (``sigma = |P'|``,
  ``k`` the heading rate per unit arc length, see :mod:`wmr_opt.planning.topp_model`);
* the tangential acceleration ``|sigma a_k + sigma' b| <= max_accel`` at both ends of
  each interval;
* the wheel torques of :mod:`wmr_opt.planning.topp_model` (affine in ``(a, b)``) at both
  ends of each interval, for every plant, within ``(1 - reserve) limit`` with the plant's
  disturbance counted against the limit;
* optionally the jerk. The profile is smoothed afterwards by a box filter of width
  ``w`` (:mod:`wmr_opt.planning.topp_profile`), whose jerk is
  ``(a(t + w/2) - a(t - w/2)) / w`` for the piecewise-constant ``a``; it is at most ``J``
  where ``|a_j - a_i| <= J w`` for every pair of intervals ``(i, j)`` that the filter
  differences (:func:`box_jerk_pairs`; rest counts as ``a = 0`` before and after). The
  pairs follow from the node times, which depend on ``b``: they are taken from the
  previous solution (the unbounded one first) and the problem is solved again,
  :data:`BOX_ITERATIONS` times; the rows are linear, so each solve is convex. The grid is
  first graded (:func:`graded_grid`) so that starts and stops have short intervals.
  Whatever the last change of node times leaves over the bound is caught by the checks
  of :func:`wmr_opt.planning.timing.optimal_trajectory`.

**Feasible by construction.** An interior-point solver meets its rows only to its stated
tolerance (Clarabel: relative primal residual ``tol_feas = 1e-8``, ``1e-4`` for an
"inaccurate" optimum), so its ``b`` may exceed a limit by that much (measured: up to
``2.2e-8`` relative, a wheel torque of the robust S-curve). After each solve
:func:`fit_to_rows` therefore scales the whole profile, ``b -> c b`` with ``c <= 1``:
every row is homogeneous of degree 1 in ``(a, b)`` (the torque rows' offsets sit inside
``lo <= 0 <= hi``), so ``c = 1 / (worst ratio of a row's value to its bound)`` makes
every row hold; ``c`` is then lowered by ulps until the rows hold as evaluated in
floating point (:func:`row_ratios`, the arithmetic of the check). The margin is thus the
solver's measured excess, never a fixed guess; the time grows by ``1/sqrt(c) - 1``,
about half that excess (at most 1.1e-8 relative on the tests' and benchmark's paths).

The solver is Clarabel through cvxpy (an interior-point conic solver).
"""

from __future__ import annotations

import logging
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from wmr_opt.config import check_fields, key
from wmr_opt.errors import ConfigError
from wmr_opt.model.params import PlantBatch
from wmr_opt.planning.topp_model import (
    PathGeometry,
    path_geometry,
    torque_rows,
    wheel_speed_factor,
)
from wmr_opt.trajectory import ArcLengthPath

logger = logging.getLogger(__name__)

#: Relative slack under which a limit counts as binding.
BINDING_TOLERANCE = 1e-3
#: Solves with the box-filter jerk pairs (each with the node times of the previous one).
BOX_ITERATIONS = 4
#: Width of the smoothing box with a jerk bound, in jerk phases ``max_accel / max_jerk``.
BOX_SHARE = 0.35
#: Bounds of that width [s].
BOX_WIDTH_S = (0.01, 1.0)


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

    max_speed_mps: float = key(0.1, "number", unit="m/s", minimum=0, exclusive=True,
                               help="path speed limit")
    max_accel_mps2: float = key(0.05, "number", unit="m/s^2", minimum=0, exclusive=True,
                                help="tangential acceleration limit")
    max_lateral_accel_mps2: float = key(0.1, "number", unit="m/s^2", minimum=0,
                                        exclusive=True,
                                        help="lateral (centripetal) acceleration limit")
    wheel_speed_limit_radps: float = key(5.0, "number", unit="rad/s", minimum=0,
                                         exclusive=True, help="speed limit of each wheel")
    wheel_torque_limit_Nm: float = key(20.0, "number", unit="N m", minimum=0, exclusive=True,
                                       help="torque limit of each wheel")
    torque_reserve: float = key(0.3, "number", minimum=0, maximum=1, maximum_exclusive=True,
                                help="fraction of the torque limit kept for the switching "
                                     "terms")
    max_jerk_mps3: float = key(0.1, "number", unit="m/s^3", minimum=0,
                               help="tangential jerk limit; 0: none")

    def __post_init__(self) -> None:
        check_fields(self, "timing")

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
    box_s : float
        Width of the smoothing box the jerk rows were written for [s] (0: no jerk bound).
    """

    s_m: np.ndarray
    b: np.ndarray
    a: np.ndarray
    duration_s: float
    solve_s: float
    iterations: int
    binding: dict[str, list[list[float]]] = field(default_factory=dict)
    box_s: float = 0.0


@dataclass(frozen=True)
class _Problem:
    """Grid data shared by the solves."""

    ds: np.ndarray  # interval lengths [m]
    ub: np.ndarray  # upper bound of b at the nodes
    ub_name: np.ndarray  # which limit gives it (index into _UB_NAMES)
    geom: PathGeometry  # the path at the nodes
    torque_a: sp.csr_matrix  # rows acting on a
    torque_b: sp.csr_matrix  # rows acting on b
    torque_lo: np.ndarray
    torque_hi: np.ndarray


#: Names of the bounds of ``s'^2``; "speed_cap" marks the caps of a local repair after
#: smoothing (see :func:`wmr_opt.planning.timing.optimal_trajectory`).
_UB_NAMES = ("speed", "lateral_accel", "wheel_speed", "speed_cap")


def _node_bounds(geom: PathGeometry, plants: PlantBatch, limits: TimingLimits
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Upper bounds of ``b`` at the nodes and the index of the limit giving each."""
    lat = np.abs(geom.sigma * geom.kappa)
    with np.errstate(divide="ignore"):
        lateral = np.where(lat > 0, limits.max_lateral_accel_mps2 / lat, np.inf)
    wheel = (limits.wheel_speed_limit_radps / wheel_speed_factor(geom, plants)) ** 2
    stack = np.stack([(limits.max_speed_mps / geom.sigma) ** 2, lateral, wheel])
    return stack.min(axis=0), stack.argmin(axis=0)


def _torque_matrices(geom: PathGeometry, plants: PlantBatch,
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
    ca, cb = rows.coefficients(geom)  # (G, 2, n)
    n = geom.kappa.size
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
           s: np.ndarray, b_cap: Callable[[np.ndarray], np.ndarray] | None = None
           ) -> _Problem:
    geom = path_geometry(path, s)
    ub, ub_name = _node_bounds(geom, plants, limits)
    if b_cap is not None:
        cap = b_cap(s)
        ub_name = np.where(cap < ub, _UB_NAMES.index("speed_cap"), ub_name)
        ub = np.minimum(ub, cap)
    ta, tb, lo, hi = _torque_matrices(geom, plants, limits)
    return _Problem(np.diff(s), ub, ub_name, geom, ta, tb, lo, hi)


def graded_grid(s_m: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Nodes equidistributing ``s / L + t(s) / T`` along a profile (same number of nodes).

    Every interval is then at most ``2 L / N`` long and at most ``2 T / N`` in time, so
    the slow ends (starts and stops) get fine nodes, which the jerk bound needs.
    """
    root = np.sqrt(np.maximum(b, 0.0))
    times = np.concatenate([[0.0], np.cumsum(2.0 * np.diff(s_m) / (root[:-1] + root[1:]))])
    monitor = s_m / s_m[-1] + times / times[-1]
    new = np.interp(np.linspace(0.0, 2.0, s_m.size), monitor, s_m)
    new[0], new[-1] = 0.0, s_m[-1]
    return new


def box_jerk_pairs(node_t_s: np.ndarray, width_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of intervals whose accelerations a box filter of ``width_s`` [s] differences.

    The profile's acceleration is constant on each interval ``[t_i, t_i+1]`` (and 0 before
    the start and after the end, intervals ``-1`` and ``N``). Filtered by a box of width
    ``w``, its jerk at ``t`` is ``(a(t + w/2) - a(t - w/2)) / w``: it is bounded by ``J``
    where ``|a_j - a_i| <= J w`` for every pair ``(i, j)`` with ``[t_i + w, t_i+1 + w]``
    overlapping ``[t_j, t_j+1]``.

    Returns
    -------
    i, j : numpy.ndarray
        Interval indices from -1 to N (``N`` = number of intervals), ``i < j``.
    """
    t = np.asarray(node_t_s, dtype=float)
    n = t.size - 1
    starts = np.concatenate([[-np.inf], t[:-1], [t[-1]]])  # intervals -1 .. N
    ends = np.concatenate([[t[0]], t[1:], [np.inf]])
    lo = np.searchsorted(ends, starts + width_s, side="left")
    hi = np.searchsorted(starts, ends + width_s, side="right") - 1
    i_idx, j_idx = [], []
    for i in range(n + 2):
        for j in range(max(lo[i], i + 1), min(hi[i], n + 1) + 1):
            i_idx.append(i - 1)
            j_idx.append(j - 1)
    return np.asarray(i_idx, dtype=int), np.asarray(j_idx, dtype=int)


def _solve_once(prob: _Problem, limits: TimingLimits,
                pairs: tuple[np.ndarray, np.ndarray, float] | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """One conic solve; ``pairs`` (from :func:`box_jerk_pairs`) switch the jerk rows on.

    The variables are scaled to order 1-100 (``b`` by ``100 / max(ub)``), which the
    interior-point solver needs for accurate solutions near rest.
    """
    n = prob.ub.size
    b_scale = 100.0 / float(np.max(prob.ub))
    bs = cp.Variable(n)  # b * b_scale
    c = cp.Variable(n)  # <= sqrt(bs)
    b = bs / b_scale
    a = cp.multiply(1.0 / (2.0 * prob.ds * b_scale), bs[1:] - bs[:-1])
    a_max = limits.max_accel_mps2
    cons = [bs[0] == 0, bs[-1] == 0, bs >= 0, bs <= prob.ub * b_scale, c >= 0,
            c <= cp.sqrt(bs)]
    sig, dsig = prob.geom.sigma, prob.geom.dsigma
    for end in (slice(0, n - 1), slice(1, n)):
        cons.append(cp.abs(cp.multiply(sig[end], a) + cp.multiply(dsig[end], b[end]))
                    <= a_max)
    u = limits.usable_torque_Nm
    torque = (prob.torque_a @ a + prob.torque_b @ b) / u
    cons += [torque <= prob.torque_hi / u, torque >= prob.torque_lo / u]
    if pairs is not None:
        pi, pj, width = pairs
        a_ext = cp.hstack([np.zeros(1), a, np.zeros(1)])
        cons.append(cp.abs(a_ext[pj + 1] - a_ext[pi + 1]) <= limits.max_jerk_mps3 * width)
    t_ref = float(np.sum(prob.ds)) / limits.max_speed_mps
    weight = 2.0 * prob.ds * math.sqrt(b_scale) / t_ref
    problem = cp.Problem(cp.Minimize(cp.sum(cp.multiply(weight, cp.inv_pos(c[:-1] + c[1:])))),
                         cons)
    try:
        with warnings.catch_warnings():  # "inaccurate" solutions are accepted and checked
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            problem.solve(solver=cp.CLARABEL)
    except cp.SolverError as exc:
        raise ConfigError(f"timing: the conic solver failed on the speed-profile problem "
                          f"({exc}); check the limits") from exc
    if problem.status == cp.OPTIMAL_INACCURATE:
        logger.debug("speed profile: the solver reports an inaccurate optimum")
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or bs.value is None:
        raise ConfigError(f"timing: the speed-profile problem is {problem.status}; "
                          "check the limits (max_speed_mps, max_accel_mps2, ...)")
    bv = np.clip(np.asarray(bs.value, dtype=float) / b_scale, 0.0, prob.ub)
    bv[0] = bv[-1] = 0.0
    bv, av, excess = fit_to_rows(prob, limits, bv, pairs)
    if excess > 0:
        logger.debug("speed profile: the solver's optimum exceeds a limit by %.3g relative; "
                     "scaled to fit", excess)
    return bv, av


def row_ratios(prob: _Problem, limits: TimingLimits, b: np.ndarray, a: np.ndarray,
               pairs: tuple[np.ndarray, np.ndarray, float] | None = None) -> np.ndarray:
    """Each row's value over its bound [-], on every interval: <= 1 where it holds.

    The rows of :func:`_solve_once`, evaluated in floating point as the check does:
    ``b / ub`` at both nodes (speed, lateral acceleration, wheel speed, caps),
    ``|sigma a + sigma' b| / max_accel`` at both ends, each wheel torque's dynamic part
    over its bound (``hi > 0`` above, ``lo < 0`` below) and, with ``pairs``, the box
    filter's jerk ``|a_j - a_i| / (J w)`` (counted on the later interval ``j``).

    Parameters
    ----------
    prob : _Problem
        The grid data.
    limits : TimingLimits
        The limits.
    b, a : numpy.ndarray
        ``s'^2`` at the nodes [m^2/s^2] and ``s''`` on the intervals [m/s^2].
    pairs : tuple, optional
        The jerk rows, as passed to :func:`_solve_once`.

    Returns
    -------
    numpy.ndarray
        Shape ``(n - 1,)``: the worst ratio on each interval (``inf`` where a bound of 0
        is exceeded).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        node = np.where(b > 0, b / prob.ub, 0.0)
        worst = np.maximum(node[:-1], node[1:])
        sig, dsig = prob.geom.sigma, prob.geom.dsigma
        for end in (slice(0, b.size - 1), slice(1, b.size)):
            tangential = np.abs(sig[end] * a + dsig[end] * b[end]) / limits.max_accel_mps2
            worst = np.maximum(worst, tangential)
        dyn = prob.torque_a @ a + prob.torque_b @ b
        torque = np.where(dyn > 0, dyn / prob.torque_hi,
                          np.where(dyn < 0, dyn / prob.torque_lo, 0.0))
        worst = np.maximum(worst, torque.reshape(-1, a.size).max(axis=0))
        if pairs is not None:
            pi, pj, width = pairs
            a_ext = np.concatenate([[0.0], a, [0.0]])
            jerk = np.abs(a_ext[pj + 1] - a_ext[pi + 1]) / (limits.max_jerk_mps3 * width)
            np.maximum.at(worst, np.clip(pj, 0, a.size - 1), jerk)
    return worst


#: Most ulp-steps of :func:`fit_to_rows` after the exact ratio (each doubles the step).
FIT_STEPS = 60


def fit_to_rows(prob: _Problem, limits: TimingLimits, b: np.ndarray,
                pairs: tuple[np.ndarray, np.ndarray, float] | None = None
                ) -> tuple[np.ndarray, np.ndarray, float]:
    """Scale a grid profile ``b -> c b`` (``c <= 1``) until every row holds exactly.

    Every row is homogeneous of degree 1 in ``(a, b)`` (``a = diff(b) / (2 ds)``), and
    the torque rows' bounds satisfy ``lo <= 0 <= hi``, so scaling by ``c = 1 / r`` (``r``
    the worst ratio of :func:`row_ratios`) makes them hold in exact arithmetic; in
    floating point ``c`` is then lowered by ``4 eps``, doubling each time, until
    :func:`row_ratios` says ``<= 1`` everywhere. The margin is the measured excess plus a
    few rounding errors of the check's own arithmetic. Scaling ``b`` by ``c`` is the
    time scaling ``s(t) -> s(sqrt(c) t)``: the profile's shape (and where each limit
    binds) is kept, its time grows by ``1/sqrt(c)``.

    Parameters
    ----------
    prob : _Problem
        The grid data.
    limits : TimingLimits
        The limits.
    b : numpy.ndarray
        ``s'^2`` at the nodes [m^2/s^2], 0 at both ends.
    pairs : tuple, optional
        The jerk rows, as passed to :func:`_solve_once`.

    Returns
    -------
    b, a : numpy.ndarray
        The fitted profile: ``s'^2`` at the nodes and ``s''`` on the intervals.
    excess : float
        ``r - 1`` before fitting (<= 0 if every row held already).

    Raises
    ------
    ConfigError
        If no positive ``c`` fits (a row whose bound is 0 is exceeded).
    """
    a = np.diff(b) / (2.0 * prob.ds)
    worst = float(np.max(row_ratios(prob, limits, b, a, pairs)))
    if worst <= 1.0:
        return b, a, worst - 1.0
    if not math.isfinite(worst):
        raise ConfigError("timing: the speed profile exceeds a limit of zero (a wheel "
                          "torque bound equal to the disturbance?); check the limits")
    scale = 1.0 / worst
    step = 4.0 * np.finfo(float).eps
    for _ in range(FIT_STEPS):
        fitted = b * scale
        a = np.diff(fitted) / (2.0 * prob.ds)
        if np.max(row_ratios(prob, limits, fitted, a, pairs)) <= 1.0:
            return fitted, a, worst - 1.0
        scale *= 1.0 - step
        step *= 2.0
    raise ConfigError(f"timing: the speed profile could not be scaled within its limits "
                      f"(worst ratio {worst:.6g})")  # not reached: c -> 0 fits


def node_times(s_m: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Times [s] of the nodes of a grid profile (constant acceleration per interval)."""
    root = np.sqrt(np.maximum(b, 0.0))
    dt = 2.0 * np.diff(s_m) / np.maximum(root[:-1] + root[1:], 1e-300)
    return np.concatenate([[0.0], np.cumsum(dt)])


def _box_jerk_solves(prob: _Problem, limits: TimingLimits, s: np.ndarray, width_s: float
                     ) -> tuple[np.ndarray, np.ndarray, int]:
    """Jerk-bounded profile for a box filter of ``width_s``: pairs from the last times."""
    b, a = _solve_once(prob, limits)
    count = 1
    for _ in range(BOX_ITERATIONS):
        pairs = box_jerk_pairs(node_times(s, b), width_s)
        b, a = _solve_once(prob, limits, pairs=(*pairs, width_s))
        count += 1
    return b, a, count


def grid_duration(s_m: np.ndarray, b: np.ndarray) -> float:
    """Travel time ``sum 2 ds / (sqrt(b_k) + sqrt(b_k+1))`` of a grid profile [s]."""
    root = np.sqrt(np.maximum(b, 0.0))
    return float(np.sum(2.0 * np.diff(s_m) / (root[:-1] + root[1:])))


def solve_grid(path: ArcLengthPath, plants: PlantBatch, limits: TimingLimits,
               grid_points: int = 500,
               b_cap: Callable[[np.ndarray], np.ndarray] | None = None) -> GridSolution:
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
    b_cap : callable, optional
        Extra upper bound of ``s'^2`` [m^2/s^2] as a function of arc length [m] (the
        local repairs of :func:`wmr_opt.planning.timing.optimal_trajectory`).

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
    s = np.linspace(0.0, path.length_m, grid_points)
    prob = _setup(path, plants, limits, s, b_cap)
    t0 = time.perf_counter()
    b, a = _solve_once(prob, limits)
    iterations = 1
    box_s = 0.0
    if limits.max_jerk_mps3 > 0:
        box_s = float(np.clip(BOX_SHARE * limits.max_accel_mps2 / limits.max_jerk_mps3,
                              *BOX_WIDTH_S))
        s = graded_grid(s, b)  # fine nodes where the profile is slow (starts, stops)
        prob = _setup(path, plants, limits, s, b_cap)
        b, a, count = _box_jerk_solves(prob, limits, s, box_s)
        iterations += count
    solve_s = time.perf_counter() - t0
    logger.info("speed profile: %d nodes, %d solves in %.3f s", grid_points, iterations,
                solve_s)
    binding = binding_intervals(s, b, a, prob, limits)
    if box_s > 0:
        binding["jerk"] = _jerk_binding(s, b, a, limits, box_s)
    return GridSolution(s, b, a, grid_duration(s, b), solve_s, iterations, binding, box_s)


def _jerk_binding(s_m: np.ndarray, b: np.ndarray, a: np.ndarray, limits: TimingLimits,
                  box_s: float) -> list[list[float]]:
    """Arc-length ranges [m] spanned by the box pairs whose jerk row binds."""
    pi, pj = box_jerk_pairs(node_times(s_m, b), box_s)
    a_ext = np.concatenate([[0.0], a, [0.0]])
    hit = np.abs(a_ext[pj + 1] - a_ext[pi + 1]) >= (1 - BINDING_TOLERANCE) * (
        limits.max_jerk_mps3 * box_s)
    active = np.zeros(a.size, dtype=bool)
    for i, j in zip(pi[hit], pj[hit], strict=True):
        active[max(i, 0):min(j, a.size - 1) + 1] = True
    return _intervals(s_m, active)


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
    sig, dsig = prob.geom.sigma, prob.geom.dsigma
    tangential = np.maximum(np.abs(sig[:-1] * a + dsig[:-1] * b[:-1]),
                            np.abs(sig[1:] * a + dsig[1:] * b[1:]))
    out["tangential_accel"] = _intervals(s_m, tangential >= (1.0 - tol) * limits.max_accel_mps2)
    torque = prob.torque_a @ a + prob.torque_b @ b
    span = limits.usable_torque_Nm
    near = (torque >= prob.torque_hi - tol * span) | (torque <= prob.torque_lo + tol * span)
    out["wheel_torque"] = _intervals(s_m, near.reshape(-1, a.size).any(axis=0))
    return out
