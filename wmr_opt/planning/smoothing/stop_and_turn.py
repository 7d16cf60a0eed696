"""The polyline driven with stops: each leg from rest to rest, turns on the spot at corners.

The fallback of the smoother (:func:`~wmr_opt.planning.smoothing.smooth.polyline_fallback`)
when no smooth path is verified: every leg is a straight line followed with the cruise
speed profile (:class:`~wmr_opt.trajectory.SpeedProfile`, at rest at both ends), and at
every corner the robot turns on the spot with a quintic smoothstep of the heading whose
peak yaw rate is bounded. Position, heading and their derivatives stay continuous.
"""

from __future__ import annotations

import math

import numpy as np

from wmr_opt.planning.smoothing.spline import clean_polyline
from wmr_opt.trajectory import (
    SMOOTHSTEP_PEAK_RATE,
    ArcLengthPath,
    LegsProfile,
    PathTrajectory,
    SpeedProfile,
)


def _smoothstep(tau: np.ndarray) -> np.ndarray:
    """``sigma(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`` and its first three derivatives."""
    tau = np.clip(tau, 0.0, 1.0)
    return np.stack([10 * tau**3 - 15 * tau**4 + 6 * tau**5,
                     30 * tau**2 - 60 * tau**3 + 30 * tau**4,
                     60 * tau - 180 * tau**2 + 120 * tau**3,
                     60 - 360 * tau + 360 * tau**2])


class StopAndTurnProfile(SpeedProfile):
    """Arc length along a polyline against time: legs from rest to rest, pauses to turn.

    Parameters
    ----------
    legs_m : sequence of float
        Leg lengths [m], > 0.
    turns_s : sequence of float
        Duration of the turn on the spot before each leg [s] (0 for none).
    speed_mps : float
        Cruise speed [m/s].
    max_accel_mps2 : float
        Peak acceleration of each leg's ramps [m/s^2].
    """

    def __init__(self, legs_m: list[float], turns_s: list[float], speed_mps: float,
                 max_accel_mps2: float) -> None:
        super().__init__(float(sum(legs_m)), speed_mps, 0.0)
        object.__setattr__(self, "legs", [SpeedProfile.with_acceleration(
            length, speed_mps, max_accel_mps2) for length in legs_m])
        starts, t = [], 0.0
        for turn_s, leg in zip(turns_s, self.legs, strict=True):
            t += turn_s
            starts.append(t)
            t += leg.duration_s
        object.__setattr__(self, "leg_starts_s", np.array(starts))
        object.__setattr__(self, "leg_offsets_m",
                           np.concatenate([[0.0], np.cumsum(legs_m)[:-1]]))
        object.__setattr__(self, "total_s", t)

    @property
    def duration_s(self) -> float:
        """Total duration [s], turns included."""
        return self.total_s

    #: Where the profile rests between legs (the turns) or has just left rest: as
    #: :class:`LegsProfile`'s.
    holds = LegsProfile.holds

    #: The leg under way at each time, and arc length with its derivatives: as
    #: :class:`LegsProfile`'s (the same legs, starts and offsets).
    leg_of = LegsProfile.leg_of
    evaluate = LegsProfile.evaluate


class StopAndTurnTrajectory(PathTrajectory):
    """A polyline driven with stops and turns on the spot at its corners.

    Parameters
    ----------
    polyline : numpy.ndarray
        ``(k, 2)`` polyline [m], ``k >= 2`` distinct points.
    path : ArcLengthPath
        The polyline fitted by arc length (what :func:`sample_profile` and the figures
        read; the positions here are the polyline's exactly).
    speed_mps : float
        Cruise speed on each leg [m/s].
    max_accel_mps2 : float
        Peak acceleration of each leg's ramps [m/s^2].
    max_yaw_rate_radps : float
        Peak yaw rate of the turns on the spot [rad/s].
    start_heading_rad : float, optional
        Heading at the start: a turn on the spot to the first leg comes first.
    """

    def __init__(self, polyline: np.ndarray, path: ArcLengthPath, speed_mps: float,
                 max_accel_mps2: float, max_yaw_rate_radps: float,
                 start_heading_rad: float | None = None) -> None:
        pts = clean_polyline(polyline)
        seg = np.diff(pts, axis=0)
        legs = np.hypot(seg[:, 0], seg[:, 1])
        headings = np.unwrap(np.arctan2(seg[:, 1], seg[:, 0]))
        first = headings[0] if start_heading_rad is None else start_heading_rad
        first += (headings[0] - first + math.pi) // (2 * math.pi) * 2 * math.pi
        self.turn_from = np.concatenate([[first], headings[:-1]])
        self.turn_by = headings - self.turn_from
        turns_s = SMOOTHSTEP_PEAK_RATE * np.abs(self.turn_by) / max_yaw_rate_radps
        self.points = pts
        self.units = seg / legs[:, None]
        super().__init__(path, StopAndTurnProfile(list(legs), list(turns_s), speed_mps,
                                                  max_accel_mps2))
        self.turns_s = turns_s

    def _derivatives(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        prof = self.profile
        s = prof.evaluate(t_s)
        which = prof.leg_of(np.clip(t_s, 0.0, self.duration_s))
        along = s[0] - prof.leg_offsets_m[which]
        u = self.units[which]  # (*S, 2)
        pos = self.points[which] + along[..., None] * u
        out = np.concatenate([pos[None], s[1:, ..., None] * u[None]])  # (5, *S, 2)
        return out[..., 0], out[..., 1]

    def _heading(self, t_s: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        prof = self.profile
        which = prof.leg_of(t_s)
        turn_start = prof.leg_starts_s[which] - self.turns_s[which]
        dur = np.where(self.turns_s[which] > 0, self.turns_s[which], 1.0)
        sig = _smoothstep((t_s - turn_start) / dur)
        sig = np.where(self.turns_s[which] > 0, sig, np.array([1.0, 0.0, 0.0, 0.0]).reshape(
            (4,) + (1,) * np.ndim(t_s)))
        delta = self.turn_by[which]
        phi = np.stack([self.turn_from[which] + delta * sig[0]]
                       + [delta * sig[k] / dur**k for k in (1, 2, 3)])
        return phi
