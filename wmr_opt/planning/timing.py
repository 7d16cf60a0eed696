"""Time parameterisation of a smoothed path: the reference trajectory the controller tracks.

The path is parameterised by true arc length (:class:`~wmr_opt.trajectory.ArcLengthPath`)
and followed at a cruise speed with smooth start and stop ramps of bounded
acceleration (:class:`~wmr_opt.trajectory.SpeedProfile`, quintic smoothstep: speed,
acceleration and jerk continuous), so ``x_r, y_r`` have continuous derivatives to third
order and ``phi_r`` to second order, as the sliding-mode law needs.
"""

from __future__ import annotations

import math

import numpy as np

from wmr_opt.errors import ConfigError
from wmr_opt.trajectory import ArcLengthPath, PathTrajectory, SpeedProfile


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
