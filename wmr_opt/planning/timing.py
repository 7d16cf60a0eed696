"""Time parameterisation of a smoothed path: the reference trajectory the controller tracks.

The path is parameterised by true arc length (:class:`~wmr_opt.trajectory.ArcLengthPath`)
and timed by one of two methods:

* ``"cruise"`` (:func:`timed_trajectory`): a cruise speed with smooth start and stop
  ramps of bounded acceleration (:class:`~wmr_opt.trajectory.SpeedProfile`, quintic
  smoothstep: speed, acceleration and jerk continuous);
* ``"optimal"`` (:func:`optimal_trajectory`): the minimum-time rest-to-rest profile
  under speed, tangential and lateral acceleration, wheel-speed, wheel-torque (robust
  over the vertices of the uncertainty box by default) and jerk limits, solved as a
  convex program (:mod:`wmr_opt.planning.topp`), smoothed and checked
  (:mod:`wmr_opt.planning.topp_profile`).

Either way ``x_r, y_r`` have continuous derivatives to third order and ``phi_r`` to
second order, as the sliding-mode law needs.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wmr_opt.config import Table, check_fields, key, key_fields, read_table, table_values
from wmr_opt.errors import ConfigError
from wmr_opt.model.params import PlantBatch, RobotParams, UncertaintyBox
from wmr_opt.planning.topp import GridSolution, TimingLimits, solve_grid
from wmr_opt.planning.topp_model import (
    path_geometry,
    path_speed_accel,
    torque_rows,
    wheel_speed_factor,
    wheel_torques,
)
from wmr_opt.planning.topp_profile import SMOOTHING_S, SmoothProfile, fitted_time_scale
from wmr_opt.trajectory import ArcLengthPath, PathTrajectory, SpeedProfile

logger = logging.getLogger(__name__)

#: The timing methods.
TIMING_METHODS = ("cruise", "optimal")
#: Most local repairs (re-solves with capped speed) after smoothing.
REPAIRS = 3
#: Slow-down factor above which a local repair is tried instead of a uniform slow-down.
REPAIR_THRESHOLD = 0.005
#: Relative margin of the speed caps of a repair.
REPAIR_MARGIN = 0.01


@dataclass(frozen=True)
class PlanTiming:
    """``[timing]`` of a map file or ``[reference.timing]`` of a plan reference: the timing.

    Its other keys are those of :class:`~wmr_opt.planning.topp.TimingLimits` (the limits of
    the ``"optimal"`` profile), held in :attr:`limits`.

    Parameters
    ----------
    method : {"cruise", "optimal"}
        The map's cruise speed with ramps, or the minimum-time profile under the limits.
    grid_points : int
        Nodes of the arc-length grid of the optimal profile.
    nominal : bool
        Bound only the nominal plant's wheel torques (else every vertex of the box, with
        the disturbance bound).
    limits : TimingLimits
        Speed, acceleration, wheel-speed [rad/s], wheel-torque [N m] and jerk limits.
    """

    method: str = key("cruise", "string", choices=("cruise", "optimal"),
                      help="cruise: the map's speed with ramps; optimal: minimum time under "
                           "the limits (a plan reference without [reference.timing] takes "
                           "its map's [timing] table)")
    grid_points: int = key(500, "integer", minimum=3,
                           help="arc-length grid of the optimal profile")
    nominal: bool = key(False, "boolean",
                        help="bound the nominal plant's torques only (default: every vertex "
                             "of the scenario's box, disturbance included)")
    limits: TimingLimits = field(default_factory=TimingLimits)

    def __post_init__(self) -> None:
        check_fields(self, "reference.timing")

    def values(self) -> dict[str, Any]:
        """The resolved timing table (method, grid points, nominal and the limits)."""
        return {**table_values(self), **table_values(self.limits)}


def read_plan_timing(table: Table) -> PlanTiming:
    """Read a timing table (its own keys, then the limits'; unknown keys are errors).

    Parameters
    ----------
    table : Table
        ``[timing]`` of a map file or ``[reference.timing]`` of a scenario; errors name
        its path (``timing.<key>``, ``reference.timing.<key>``).

    Returns
    -------
    PlanTiming
    """
    names = [name for name, _s, _d, _r in key_fields(PlanTiming)]
    own = Table({name: table.raw(name) for name in names if table.has(name)}, table.path)
    timing = read_table(PlanTiming, own)
    for name in names:  # known keys here, for the message of an unknown one
        table.raw(name, None)
    return dataclasses.replace(timing, limits=read_table(TimingLimits, table))


def timed_trajectory(path: ArcLengthPath, speed_mps: float = 0.1,
                     max_accel_mps2: float | None = 0.05) -> PathTrajectory:
    """Follow ``path`` at ``speed_mps`` with ramps of peak acceleration ``max_accel_mps2``.

    Parameters
    ----------
    path : ArcLengthPath
        Smooth path [m].
    speed_mps : float
        Cruise speed [m/s], > 0.
    max_accel_mps2 : float or None
        Peak tangential acceleration of the start and stop ramps [m/s^2]; ``None``
        starts and ends at cruise speed.

    Returns
    -------
    PathTrajectory
        Starts at rest (with ramps) at the path's start and ends exactly at its end.
    """
    if not (isinstance(speed_mps, (int, float)) and math.isfinite(speed_mps)
            and speed_mps > 0):
        raise ConfigError(f"speed_mps: expected a positive speed in m/s, got {speed_mps!r}")
    profile = SpeedProfile.with_acceleration(path.length_m, float(speed_mps), max_accel_mps2)
    return PathTrajectory(path, profile)


#: Width of each smoothing box of :func:`bounded_cruise_trajectory`, times ``speed / accel``:
#: ``w1 + w2 = 0.875 v / a``, so its ramps from and to rest take the cruise ramps' time
#: (``v / a`` of constant acceleration plus the smoothing, ``1.875 v / a`` in all).
BOUNDED_SMOOTHING = 0.4375
#: Station spacing of the curvature sampled for the speed caps [m].
CAP_SPACING_M = 0.00025
#: Relative margin of the speed caps, for the curvature between the stations (measured:
#: a cubic spline's peak between stations 0.5 mm apart is 0.07 % above the samples').
CAP_MARGIN = 0.01
#: Nodes of the speed grid per distance the smoothing reaches (the window's nodes: the
#: cost of each evaluation).
NODES_PER_REACH = 16


@dataclass(frozen=True)
class SlowPiece:
    """A stretch of a path sharper than the map's bounds, and how slowly it is driven.

    Attributes
    ----------
    start_m, end_m : float
        Where the path exceeds a bound [m of arc length].
    speed_mps : float
        The speed cap there (the lowest of ``v kappa_max / |kappa|`` and
        ``v sqrt(rate_max / |dkappa/ds|)``) [m/s]; the profile keeps below it.
    """

    start_m: float
    end_m: float
    speed_mps: float


def curvature_speed_caps(path: ArcLengthPath, s_m: np.ndarray, speed_mps: float,
                         max_curvature_per_m: float, max_curvature_rate_per_m2: float
                         ) -> np.ndarray:
    """Speed caps [m/s] that keep a path's yaw rate and yaw acceleration within the bounds.

    ``min(v, v kappa_max / |kappa|, v sqrt(rate_max / |dkappa/ds|))`` at ``s_m``: there
    the yaw rate ``u kappa`` and the yaw acceleration's path part ``u^2 dkappa/ds`` at the
    speed ``u`` are at most what a path within the bounds asks at ``v``. A bound that is
    0 or not finite is not applied.

    Parameters
    ----------
    path : ArcLengthPath
        The path [m].
    s_m : numpy.ndarray
        Arc-length stations [m].
    speed_mps : float
        Cruise speed ``v`` [m/s].
    max_curvature_per_m, max_curvature_rate_per_m2 : float
        The map's bounds [1/m], [1/m^2].

    Returns
    -------
    numpy.ndarray
        Shaped like ``s_m``; ``speed_mps`` where the path is within the bounds.
    """
    from wmr_opt.planning.smoothing.verify import curvature_profile

    kappa, rate = (np.abs(x) for x in curvature_profile(path, np.asarray(s_m, dtype=float)))
    cap = np.full(kappa.shape, float(speed_mps))
    with np.errstate(divide="ignore"):
        if math.isfinite(max_curvature_per_m) and max_curvature_per_m > 0:
            over = kappa > max_curvature_per_m
            cap[over] = speed_mps * max_curvature_per_m / kappa[over]
        if math.isfinite(max_curvature_rate_per_m2) and max_curvature_rate_per_m2 > 0:
            over = rate > max_curvature_rate_per_m2
            cap[over] = np.minimum(cap[over], speed_mps * np.sqrt(
                max_curvature_rate_per_m2 / rate[over]))
    return cap


def _slow_pieces(s_m: np.ndarray, cap: np.ndarray, speed_mps: float,
                 merge_gap_m: float = 0.0) -> list[SlowPiece]:
    """The runs of stations where ``cap < speed_mps``, each with its lowest cap.

    Runs less than ``merge_gap_m`` [m] apart are one piece (the profile slows for them
    together).
    """
    below = cap < speed_mps
    edges = np.flatnonzero(np.diff(np.concatenate([[0], below.astype(np.int8), [0]])))
    runs: list[list[int]] = []
    for lo, hi in zip(edges[::2], edges[1::2], strict=True):
        if runs and s_m[lo] - s_m[runs[-1][1] - 1] < merge_gap_m:
            runs[-1][1] = hi
        else:
            runs.append([lo, hi])
    return [SlowPiece(float(s_m[lo]), float(s_m[hi - 1]), float(np.min(cap[lo:hi])))
            for lo, hi in runs]


def _speed_caps(path: ArcLengthPath, speed_mps: float, max_accel_mps2: float,
                max_curvature_per_m: float, max_curvature_rate_per_m2: float
                ) -> tuple[np.ndarray, np.ndarray, float, list[SlowPiece]]:
    """Stations [m], their speed caps [m/s], the smoothing's reach [m] and the slow pieces."""
    length = path.length_m
    stations = np.linspace(0.0, length, max(61, int(math.ceil(length / CAP_SPACING_M)) + 1))
    cap = curvature_speed_caps(path, stations, speed_mps, max_curvature_per_m,
                               max_curvature_rate_per_m2)
    width = BOUNDED_SMOOTHING * speed_mps / max_accel_mps2
    spacing = float(stations[1] - stations[0])
    reach = speed_mps * 2.0 * width + 2.0 * spacing  # positions averaged by the smoothing
    pieces = _slow_pieces(stations, cap, speed_mps, reach) if np.any(cap < speed_mps) else []
    return stations, cap, reach, pieces


def slow_pieces(path: ArcLengthPath, speed_mps: float, max_accel_mps2: float,
                max_curvature_per_m: float, max_curvature_rate_per_m2: float = math.inf
                ) -> list[SlowPiece]:
    """Where :func:`bounded_cruise_trajectory` slows the path down, and to what speed.

    Parameters
    ----------
    path : ArcLengthPath
        Smooth path [m].
    speed_mps, max_accel_mps2 : float
        Cruise speed [m/s] and peak tangential acceleration [m/s^2], both > 0.
    max_curvature_per_m, max_curvature_rate_per_m2 : float
        The map's bounds [1/m], [1/m^2].

    Returns
    -------
    list of SlowPiece
        Empty for a path within the bounds (driven at the cruise speed all the way).
    """
    return _speed_caps(path, float(speed_mps), float(max_accel_mps2), max_curvature_per_m,
                       max_curvature_rate_per_m2)[3]


def bounded_cruise_trajectory(path: ArcLengthPath, speed_mps: float, max_accel_mps2: float,
                              max_curvature_per_m: float,
                              max_curvature_rate_per_m2: float = math.inf
                              ) -> tuple[PathTrajectory, list[SlowPiece]]:
    """The cruise timing, slowed only where the path is sharper than the map's bounds.

    A path within the bounds gets :func:`timed_trajectory` (the same reference, bit for
    bit). Otherwise the speed is capped by :func:`curvature_speed_caps` where the path is
    sharper, the caps are spread by the distance the smoothing reaches (the lowest cap
    within ``v (w1 + w2)`` of each point), and the fastest rest-to-rest profile under
    them (on the robot's speed ``|dP/ds| s'``) with the acceleration ``max_accel_mps2`` is
    found by a forward and a backward
    pass on an arc-length grid (constant acceleration between nodes: the exact optimum of
    a speed cap and an acceleration limit). That grid profile is smoothed in time by two
    boxes of ``BOUNDED_SMOOTHING v / a`` (:class:`~wmr_opt.planning.topp_profile.
    SmoothProfile`), so position has continuous derivatives to third order; the smoothed
    speed and acceleration are averages of the grid's, so the speed stays within each cap
    (the cap spread covers the window) and at the cruise speed away from the sharp pieces
    and their ramps, and the acceleration within ``max_accel_mps2``.

    Parameters
    ----------
    path : ArcLengthPath
        Smooth path [m].
    speed_mps : float
        Cruise speed [m/s], > 0.
    max_accel_mps2 : float
        Peak tangential acceleration [m/s^2], > 0.
    max_curvature_per_m, max_curvature_rate_per_m2 : float
        The map's bounds [1/m], [1/m^2].

    Returns
    -------
    trajectory : PathTrajectory
        The timed reference.
    pieces : list of SlowPiece
        Where the path exceeds a bound (empty: the plain cruise timing).
    """
    speed = float(speed_mps)
    if not (math.isfinite(speed) and speed > 0):
        raise ConfigError(f"speed_mps: expected a positive speed in m/s, got {speed_mps!r}")
    if max_accel_mps2 is None or not (math.isfinite(max_accel_mps2) and max_accel_mps2 > 0):
        raise ConfigError(f"max_accel_mps2: expected a positive acceleration in m/s^2, got "
                          f"{max_accel_mps2!r}")
    length = path.length_m
    stations, cap, reach, pieces = _speed_caps(path, speed, max_accel_mps2,
                                               max_curvature_per_m, max_curvature_rate_per_m2)
    if not pieces:
        return timed_trajectory(path, speed, max_accel_mps2), []
    from scipy.ndimage import minimum_filter1d  # here: only a path over the bounds needs it

    width = BOUNDED_SMOOTHING * speed / max_accel_mps2
    spacing = float(stations[1] - stations[0])
    # the caps bound the robot's speed |dP/ds| s' (|dP/ds| is 1 to the fit's accuracy:
    # 1 % off at a kink of the paper's spline), the profile's s'
    tangent = np.linalg.norm(path.evaluate(stations)[1], axis=-1)
    cap = np.where(cap < speed, np.minimum(speed, cap * (1.0 - CAP_MARGIN) / tangent), speed)
    spread = minimum_filter1d(cap, 2 * int(math.ceil(reach / spacing)) + 1, mode="nearest")
    nodes = np.linspace(0.0, length, max(3, min(stations.size, int(math.ceil(
        NODES_PER_REACH * length / reach)) + 1)))
    # each node's cap: the lowest spread cap within a node interval of it
    per_node = int(math.ceil((nodes[1] - nodes[0]) / spacing)) + 1
    ceiling = minimum_filter1d(spread, 2 * per_node + 1, mode="nearest")
    b = np.interp(nodes, stations, ceiling) ** 2
    step = 2.0 * max_accel_mps2 * np.diff(nodes)
    b[0] = b[-1] = 0.0
    for k in range(1, b.size):  # forward: accelerate at most max_accel_mps2
        b[k] = min(b[k], b[k - 1] + step[k - 1])
    for k in range(b.size - 2, -1, -1):  # backward: brake at most max_accel_mps2
        b[k] = min(b[k], b[k + 1] + step[k])
    profile = SmoothProfile(nodes, b, (width, width))
    trajectory = PathTrajectory(path, profile)
    logger.warning("the smoothed path exceeds the map's curvature bounds on %d piece(s) of "
                   "its %.3f m: cruise speed %.4g m/s lowered there only, %s (duration "
                   "%.2f s)", len(pieces), length, speed,
                   ", ".join(f"to {p.speed_mps:.4g} m/s at s = {p.start_m:.3f}-"
                             f"{p.end_m:.3f} m" for p in pieces), trajectory.duration_s)
    return trajectory, pieces


def sample_trajectory(trajectory: PathTrajectory, period_s: float = 0.05
                      ) -> dict[str, list[float]]:
    """Sample a trajectory every ``period_s`` (and at its end) for output.

    Returns
    -------
    dict
        ``t_s``, ``x_m``, ``y_m``, ``heading_rad`` lists.
    """
    if not (math.isfinite(period_s) and period_s > 0):
        raise ConfigError(f"sample period: expected a positive time in s, got {period_s!r}")
    t = np.arange(0.0, trajectory.duration_s, period_s)
    t = np.append(t, trajectory.duration_s)
    ref = trajectory.evaluate(t)
    return {"t_s": t.tolist(), "x_m": ref.x[0].tolist(), "y_m": ref.y[0].tolist(),
            "heading_rad": ref.phi[0].tolist()}


@dataclass(frozen=True)
class TimingReport:
    """Diagnostics of a timed trajectory.

    Attributes
    ----------
    method : str
        ``"cruise"`` or ``"optimal"``.
    duration_s : float
        Duration of the trajectory [s].
    solve_s : float
        Wall time of the convex solves [s] (0 for cruise).
    grid_points : int
        Nodes of the arc-length grid (0 for cruise).
    binding : dict
        Limit name to ``[s_start, s_end]`` arc-length intervals [m] where it binds in the
        grid optimum (empty for cruise).
    grid_duration_s : float
        Duration of the grid optimum before smoothing and slow-down [s].
    time_scale : float
        Uniform slow-down applied after smoothing so every limit holds [-].
    robust_plants : int
        Number of plants whose torques were bounded.
    repairs : int
        Local repairs (re-solves with capped speed) after smoothing.
    """

    method: str
    duration_s: float
    solve_s: float = 0.0
    grid_points: int = 0
    binding: dict[str, list[list[float]]] = field(default_factory=dict)
    grid_duration_s: float = 0.0
    time_scale: float = 1.0
    robust_plants: int = 0
    repairs: int = 0

    def as_dict(self) -> dict:
        """The report as JSON-ready values."""
        return {"method": self.method, "duration_s": self.duration_s,
                "solve_s": self.solve_s, "grid_points": self.grid_points,
                "binding": self.binding, "grid_duration_s": self.grid_duration_s,
                "time_scale": self.time_scale, "robust_plants": self.robust_plants,
                "repairs": self.repairs}


def timing_plants(robot: RobotParams | None = None, box: UncertaintyBox | None = None,
                  nominal_only: bool = False) -> PlantBatch:
    """The plants whose torques the optimal profile bounds.

    Parameters
    ----------
    robot : RobotParams, optional
        Nominal robot; the paper's by default.
    box : UncertaintyBox, optional
        Uncertainty box; the default box by default.
    nominal_only : bool
        Only the nominal plant, without disturbance.

    Returns
    -------
    PlantBatch
        One plant, or every vertex of the box (64 with the default box).
    """
    robot = robot or RobotParams()
    if nominal_only:
        return PlantBatch.single(robot)
    return (box or UncertaintyBox()).vertices(robot)


def limit_ratios(profile: SmoothProfile, path: ArcLengthPath, plants: PlantBatch,
                 limits: TimingLimits) -> tuple[np.ndarray, np.ndarray]:
    """Slow-down each checked instant of ``profile`` needs to keep every limit.

    At :meth:`SmoothProfile.check_times`: speed and wheel speed scale with ``1/lam``;
    tangential, lateral acceleration and the dynamic part of each torque with
    ``1/lam^2``; jerk with ``1/lam^3``.

    Returns
    -------
    s_m, lam : numpy.ndarray
        Arc length [m] of each checked instant and the factor it needs (<= 1 if none).
    """
    s = profile.evaluate(profile.check_times())
    geom = path_geometry(path, s[0])
    speed, accel = path_speed_accel(geom, s[2], s[1] ** 2)
    lateral = np.abs(geom.sigma * geom.kappa) * s[1] ** 2
    need = [speed / limits.max_speed_mps, np.sqrt(np.abs(accel) / limits.max_accel_mps2),
            np.sqrt(lateral / limits.max_lateral_accel_mps2),
            wheel_speed_factor(geom, plants) * np.abs(s[1]) / limits.wheel_speed_limit_radps]
    rows = torque_rows(plants, limits.usable_torque_Nm)
    ca, cb = rows.coefficients(geom)
    dyn = ca * s[2] + cb * s[1] ** 2  # (G, 2, n)
    hi, lo = rows.hi[:, :, None], rows.lo[:, :, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(dyn > 0, dyn / hi, dyn / lo)
    need.append(np.sqrt(np.maximum(np.nanmax(ratio, axis=(0, 1)), 0.0)))
    if limits.max_jerk_mps3 > 0:
        need.append(np.cbrt(np.abs(s[3]) / limits.max_jerk_mps3))
    return s[0], np.max(np.stack(need), axis=0)


def _smoothed(grid: GridSolution, limits: TimingLimits) -> SmoothProfile:
    """The grid optimum smoothed (by the box its jerk rows were written for, if any)."""
    w1 = grid.box_s if limits.max_jerk_mps3 > 0 else SMOOTHING_S
    return SmoothProfile(grid.s_m, grid.b, (w1, SMOOTHING_S))


def _tightened_cap(grid: GridSolution, profile: SmoothProfile, s_check: np.ndarray,
                   lam: np.ndarray, cap: np.ndarray, s_fine: np.ndarray) -> np.ndarray:
    """Lower the cap of ``s'^2`` around every instant that needs a slow-down.

    Around each such instant (within the distance travelled during the smoothing
    window, plus two grid intervals) the cap becomes the grid profile's ``s'^2``
    divided by ``lam^2`` and by ``1 + REPAIR_MARGIN``.
    """
    b_fine = np.interp(s_fine, grid.s_m, grid.b)
    reach = (float(np.sqrt(grid.b.max())) * sum(profile.widths_s)
             + 2.0 * float(np.max(np.diff(grid.s_m))))
    out = cap.copy()
    for s0, factor in zip(s_check[lam > 1.0], lam[lam > 1.0], strict=True):
        lo, hi = np.searchsorted(s_fine, [s0 - reach, s0 + reach])
        window = b_fine[lo:hi] / (factor**2 * (1.0 + REPAIR_MARGIN))
        out[lo:hi] = np.minimum(out[lo:hi], window)
    return out


def optimal_trajectory(path: ArcLengthPath, limits: TimingLimits | None = None,
                       plants: PlantBatch | None = None, grid_points: int = 500
                       ) -> tuple[PathTrajectory, TimingReport]:
    """The minimum-time rest-to-rest trajectory along ``path`` under ``limits``.

    The grid optimum (:func:`~wmr_opt.planning.topp.solve_grid`) is smoothed
    (:class:`~wmr_opt.planning.topp_profile.SmoothProfile`) and checked; where the
    smoothed profile exceeds a limit (the smoothing shifts speed along the path, which
    matters where the curvature changes quickly) the grid problem is solved again with
    ``s'^2`` capped locally (up to :data:`REPAIRS` times), and any excess left is
    removed by a uniform slow-down.

    Parameters
    ----------
    path : ArcLengthPath
        Smooth path [m].
    limits : TimingLimits, optional
        The limits; :class:`~wmr_opt.planning.topp.TimingLimits` defaults otherwise.
    plants : PlantBatch, optional
        Plants whose wheel torques are bounded; by default the 64 vertices of the default
        uncertainty box around the paper's robot (see :func:`timing_plants`).
    grid_points : int
        Nodes of the arc-length grid.

    Returns
    -------
    trajectory : PathTrajectory
        The timed reference (a :class:`~wmr_opt.planning.topp_profile.SmoothProfile`).
    report : TimingReport
        Solve diagnostics and the binding limits.

    Raises
    ------
    ConfigError
        For infeasible limits (e.g. a torque limit below the disturbance bound).
    """
    limits = limits or TimingLimits()
    plants = plants if plants is not None else timing_plants()
    s_fine = np.linspace(0.0, path.length_m, 4 * grid_points)
    cap = np.full(s_fine.size, np.inf)
    solve_s = 0.0
    for attempt in range(REPAIRS + 1):
        b_cap = None if attempt == 0 else (lambda s, c=cap: np.interp(s, s_fine, c))
        grid = solve_grid(path, plants, limits, grid_points, b_cap)
        solve_s += grid.solve_s
        profile = _smoothed(grid, limits)
        s_check, lam = limit_ratios(profile, path, plants, limits)
        if lam.max() <= 1.0 + REPAIR_THRESHOLD or attempt == REPAIRS:
            break
        cap = _tightened_cap(grid, profile, s_check, lam, cap, s_fine)
    profile = profile.scaled(fitted_time_scale(lam, profile.rounding()))
    logger.info("optimal timing: grid %.3f s, %d repairs, smoothed and scaled x%.4f: %.3f s",
                grid.duration_s, attempt, profile.time_scale, profile.duration_s)
    report = TimingReport("optimal", profile.duration_s, solve_s, grid_points,
                          grid.binding, grid.duration_s, profile.time_scale, len(plants),
                          attempt)
    return PathTrajectory(path, profile), report


def time_path(path: ArcLengthPath, method: str = "cruise", *, speed_mps: float = 0.1,
              max_accel_mps2: float | None = 0.05, limits: TimingLimits | None = None,
              plants: PlantBatch | None = None, grid_points: int = 500
              ) -> tuple[PathTrajectory, TimingReport]:
    """Time ``path`` by ``method`` (``"cruise"`` or ``"optimal"``).

    Parameters
    ----------
    path : ArcLengthPath
        Smooth path [m].
    method : str
        One of :data:`TIMING_METHODS`.
    speed_mps, max_accel_mps2 : float
        Cruise speed [m/s] and ramp acceleration [m/s^2] of ``"cruise"``.
    limits, plants, grid_points
        As :func:`optimal_trajectory`.

    Returns
    -------
    trajectory : PathTrajectory
        The timed reference.
    report : TimingReport
        Its diagnostics.
    """
    if method == "cruise":
        traj = timed_trajectory(path, speed_mps, max_accel_mps2)
        return traj, TimingReport("cruise", traj.duration_s)
    if method == "optimal":
        return optimal_trajectory(path, limits, plants, grid_points)
    raise ConfigError(f"timing.method: expected one of {', '.join(TIMING_METHODS)}, "
                      f"got {method!r}")


def sample_profile(trajectory: PathTrajectory, period_s: float = 0.05,
                   plant: PlantBatch | None = None) -> dict[str, list]:
    """Arc length, curvature, speed, acceleration and feed-forward torques along a trajectory.

    Parameters
    ----------
    trajectory : PathTrajectory
        A timed path.
    period_s : float
        Sampling period [s]; the end is always sampled (the times of
        :func:`sample_trajectory`).
    plant : PlantBatch, optional
        The plant of the feed-forward torques (its first plant); the nominal paper robot
        without disturbance by default.

    Returns
    -------
    dict
        ``arc_length_m``, ``curvature_per_m``, ``speed_mps``, ``accel_mps2`` lists and
        ``wheel_torque_Nm`` as ``[right, left]`` pairs [N m].
    """
    if not (math.isfinite(period_s) and period_s > 0):
        raise ConfigError(f"sample period: expected a positive time in s, got {period_s!r}")
    t = np.append(np.arange(0.0, trajectory.duration_s, period_s), trajectory.duration_s)
    s = trajectory.profile.evaluate(t)
    geom = path_geometry(trajectory.path, s[0])
    speed, accel = path_speed_accel(geom, s[2], s[1] ** 2)
    plant = plant if plant is not None else PlantBatch.single(RobotParams())
    first = PlantBatch(plant.params[:1], plant.disturbance_Nm[:1])
    tau = wheel_torques(geom, s[2], s[1] ** 2, first)[0]
    return {"arc_length_m": s[0].tolist(), "curvature_per_m": geom.curvature_per_m.tolist(),
            "speed_mps": speed.tolist(), "accel_mps2": accel.tolist(),
            "wheel_torque_Nm": tau.tolist()}


def speed_bounds(path: ArcLengthPath, s_m: np.ndarray, limits: TimingLimits,
                 plants: PlantBatch) -> dict[str, np.ndarray]:
    """The pointwise speed bounds of the optimal profile, as robot speeds along ``path``.

    Parameters
    ----------
    path : ArcLengthPath
        Smooth path [m].
    s_m : numpy.ndarray
        Arc-length stations [m].
    limits : TimingLimits
        The limits.
    plants : PlantBatch
        The plants whose wheel speeds are bounded (the worst one binds).

    Returns
    -------
    dict
        ``speed_limit_mps`` (``max_speed_mps``), ``lateral_mps`` (``sqrt(a_lat / |kappa|)``,
        ``inf`` where straight) and ``wheel_speed_mps`` (``omega_max r / (1 + b_h |kappa|)``
        for the worst plant), each shaped like ``s_m`` [m/s].
    """
    geom = path_geometry(path, np.asarray(s_m, dtype=float))
    curvature = np.abs(geom.curvature_per_m)
    with np.errstate(divide="ignore"):
        lateral = np.where(curvature > 0,
                           np.sqrt(limits.max_lateral_accel_mps2 / curvature), np.inf)
    wheel = geom.sigma * limits.wheel_speed_limit_radps / wheel_speed_factor(geom, plants)
    return {"speed_limit_mps": np.full(np.shape(curvature), limits.max_speed_mps),
            "lateral_mps": lateral, "wheel_speed_mps": wheel}


def torque_envelope(trajectory: PathTrajectory, t_s: np.ndarray, plants: PlantBatch
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Smallest and largest feed-forward wheel torques over ``plants`` at times ``t_s``.

    Parameters
    ----------
    trajectory : PathTrajectory
        A timed path.
    t_s : numpy.ndarray
        Times [s], shape ``(n,)``.
    plants : PlantBatch
        The plants (with their constant disturbances).

    Returns
    -------
    tuple of numpy.ndarray
        ``(low, high)``, each ``(n, 2)``: ``[tau_R, tau_L]`` [N m].
    """
    s = trajectory.profile.evaluate(np.asarray(t_s, dtype=float))
    tau = wheel_torques(path_geometry(trajectory.path, s[0]), s[2], s[1] ** 2, plants)
    return tau.min(axis=0), tau.max(axis=0)
