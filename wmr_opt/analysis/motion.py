"""Steady motion on a circle or a line, and the loop's timing: what the analysis linearises about.

For uniform motion on a circle (or a line, curvature 0) the tracking-error dynamics are
time-invariant in the frame that moves with the reference (docs/equations.md §9.1): the
analysis works at one instant of a canonical reference, at the origin heading along +x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wmr_opt.errors import ConfigError


@dataclass(frozen=True)
class SteadyMotion:
    """Uniform motion of the reference: constant speed and constant curvature.

    Parameters
    ----------
    speed_mps : float
        Reference speed V [m/s], > 0.
    curvature_1pm : float
        Signed curvature kappa [1/m]: 1/R counter-clockwise, -1/R clockwise, 0 on a line.
    """

    speed_mps: float = 0.1
    curvature_1pm: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.speed_mps) and self.speed_mps > 0):
            raise ConfigError(f"reference.speed_mps: expected a positive speed, got "
                              f"{self.speed_mps}")
        if not math.isfinite(self.curvature_1pm):
            raise ConfigError(f"reference: expected a finite curvature, got "
                              f"{self.curvature_1pm} 1/m")

    @property
    def yaw_rate_radps(self) -> float:
        """The reference's yaw rate Omega = V kappa [rad/s]."""
        return self.speed_mps * self.curvature_1pm

    def reference_vector(self) -> np.ndarray:
        """The law's reference inputs (REFERENCE_NAMES order) at the canonical instant.

        The reference point is at the origin heading along +x, turning at
        ``Omega = V kappa``: ``x_r' = V``, ``x_r''' = -V Omega^2``, ``y_r'' = V Omega``,
        ``phi_r' = Omega``, the rest 0 (and ``ref_stopped = 0``).

        Returns
        -------
        numpy.ndarray
            Shape (12,) [m, m/s, m/s^2, m/s^3 (x then y), rad, rad/s, rad/s^2, flag].
        """
        v, om = self.speed_mps, self.yaw_rate_radps
        return np.array([0.0, v, 0.0, -v * om * om, 0.0, 0.0, v * om, 0.0,
                         0.0, om, 0.0, 0.0])


@dataclass(frozen=True)
class LoopTiming:
    """Timing of the sampled, delayed loop (docs/equations.md §9.2).

    Frame k is exposed at ``t_k = k T``; its torque is applied from ``t_k + L`` until the
    next update.

    Parameters
    ----------
    period_s : float
        Update (frame) period T [s], > 0.
    latency_s : float
        Exposure-to-torque latency L [s], >= 0.
    predict : bool
        Whether the law sees the state predicted over L with the nominal model (and the
        reference at ``t_k + L``) instead of the state at ``t_k``.
    law_period_s : float
        0: the torque is held from each frame's arrival to the next (the law runs once per
        frame). > 0 (with ``predict``): the law runs every ``law_period_s`` on the estimate
        carried between frames with the nominal model, as the simulator's kernel does
        (:mod:`wmr_opt.analysis.multirate`) [s].
    """

    period_s: float
    latency_s: float = 0.0
    predict: bool = False
    law_period_s: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.period_s) and self.period_s > 0):
            raise ConfigError(f"measurement: expected an update period > 0 s, got "
                              f"{self.period_s}")
        if not (math.isfinite(self.latency_s) and self.latency_s >= 0):
            raise ConfigError(f"measurement.latency_s: expected a latency >= 0 s, got "
                              f"{self.latency_s}")
        if self.law_period_s < 0 or (self.law_period_s > 0 and not self.predict):
            raise ConfigError(f"analysis: a law period ({self.law_period_s} s) needs "
                              f"prediction (the estimate carried between frames)")

    @property
    def multirate(self) -> bool:
        """Whether the law runs between frames on the carried estimate (the kernel's way)."""
        return self.law_period_s > 0

    @property
    def uses_predictor(self) -> bool:
        """Whether the law's linearisation includes the predictor over the latency."""
        return self.predict and not self.multirate

    @property
    def whole_periods(self) -> int:
        """Whole update periods in the latency, d = floor(L / T)."""
        return int(math.floor(self.latency_s / self.period_s + 1e-9))

    @property
    def fraction_s(self) -> float:
        """The fractional part of the latency, tau = L - d T in [0, T) [s]."""
        return max(0.0, self.latency_s - self.whole_periods * self.period_s)
