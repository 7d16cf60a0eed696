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

import logging
import math
from dataclasses import dataclass, field

import numpy as np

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
from wmr_opt.planning.topp_profile import JERK_WIDTH, SCALE_MARGIN, SMOOTHING_S, SmoothProfile
from wmr_opt.trajectory import ArcLengthPath, PathTrajectory, SpeedProfile

logger = logging.getLogger(__name__)

#: The timing methods.
TIMING_METHODS = ("cruise", "optimal")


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
    """

    method: str
    duration_s: float
    solve_s: float = 0.0
    grid_points: int = 0
    binding: dict[str, list[list[float]]] = field(default_factory=dict)
    grid_duration_s: float = 0.0
    time_scale: float = 1.0
    robust_plants: int = 0

    def as_dict(self) -> dict:
        """The report as JSON-ready values."""
        return {"method": self.method, "duration_s": self.duration_s,
                "solve_s": self.solve_s, "grid_points": self.grid_points,
                "binding": self.binding, "grid_duration_s": self.grid_duration_s,
                "time_scale": self.time_scale, "robust_plants": self.robust_plants}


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


def required_time_scale(profile: SmoothProfile, path: ArcLengthPath, plants: PlantBatch,
                        limits: TimingLimits) -> float:
    """Smallest uniform slow-down ``lam >= 1`` under which ``profile`` keeps every limit.

    Checked at :meth:`SmoothProfile.check_times`: speed and wheel speed scale with
    ``1/lam``; tangential, lateral acceleration and the dynamic part of each torque with
    ``1/lam^2``; jerk with ``1/lam^3``.
    """
    s = profile.evaluate(profile.check_times())
    geom = path_geometry(path, s[0])
    speed, accel = path_speed_accel(geom, s[2], s[1] ** 2)
    lateral = np.abs(geom.sigma * geom.kappa) * s[1] ** 2
    need = [1.0, float(np.max(speed)) / limits.max_speed_mps,
            math.sqrt(float(np.max(np.abs(accel))) / limits.max_accel_mps2),
            math.sqrt(float(np.max(lateral)) / limits.max_lateral_accel_mps2),
            float(np.max(wheel_speed_factor(geom, plants) * np.abs(s[1])))
            / limits.wheel_speed_limit_radps]
    rows = torque_rows(plants, limits.usable_torque_Nm)
    ca, cb = rows.coefficients(geom)
    dyn = ca * s[2] + cb * s[1] ** 2  # (G, 2, n)
    hi, lo = rows.hi[:, :, None], rows.lo[:, :, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(dyn > 0, dyn / hi, dyn / lo)
    need.append(math.sqrt(max(float(np.nanmax(ratio)), 0.0)))
    if limits.max_jerk_mps3 > 0:
        need.append((float(np.max(np.abs(s[3]))) / limits.max_jerk_mps3) ** (1.0 / 3.0))
    return max(need)


def optimal_trajectory(path: ArcLengthPath, limits: TimingLimits | None = None,
                       plants: PlantBatch | None = None, grid_points: int = 500
                       ) -> tuple[PathTrajectory, TimingReport]:
    """The minimum-time rest-to-rest trajectory along ``path`` under ``limits``.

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
    grid: GridSolution = solve_grid(path, plants, limits, grid_points)
    dt = 2.0 * np.diff(grid.s_m) / np.maximum(np.sqrt(grid.b[:-1]) + np.sqrt(grid.b[1:]),
                                              1e-300)
    w1 = SMOOTHING_S
    if limits.max_jerk_mps3 > 0:
        w1 = max(SMOOTHING_S, JERK_WIDTH * float(np.max(dt)))
    profile = SmoothProfile(grid.s_m, grid.b, (w1, SMOOTHING_S))
    scale = required_time_scale(profile, path, plants, limits)
    if scale > 1.0 + 1e-9:  # not for rounding errors
        profile = profile.scaled(scale * (1.0 + SCALE_MARGIN))
    logger.info("optimal timing: grid %.3f s, smoothed and scaled x%.4f: %.3f s",
                grid.duration_s, profile.time_scale, profile.duration_s)
    report = TimingReport("optimal", profile.duration_s, grid.solve_s, grid_points,
                          grid.binding, grid.duration_s, profile.time_scale, len(plants))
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
