"""The robot behind the emulated board: the model integrated at 1 ms, read by encoders.

The reduced dynamics of :mod:`wmr_opt.model.dynamics` (NumPy right-hand side) are stepped
with classical RK4 under the torques the firmware applies; the wheel angles follow from the
forward speed and yaw rate (rolling without slipping) and are quantised to encoder counts.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from wmr_opt.model.dynamics import reduced_rhs
from wmr_opt.model.params import RobotParams

#: Encoder resolution of the emulated board [counts per wheel revolution].
ENCODER_COUNTS_PER_REV = 4096
#: Integration step of the emulated plant [s].
PLANT_STEP_S = 0.001


class EncoderPlant:
    """The robot model with two wheel encoders.

    Parameters
    ----------
    robot : RobotParams
        The true plant.
    initial_state : sequence of float
        ``[x_m, y_m, phi_rad, v_mps, w_radps]``.
    disturbance_Nm : sequence of float
        Constant input disturbance on ``u1, u2`` [N m].
    step_s : float
        RK4 step [s].
    counts_per_rev : int
        Encoder counts per wheel revolution.
    """

    def __init__(self, robot: RobotParams, initial_state: Sequence[float] = (0, 0, 0, 0, 0),
                 disturbance_Nm: Sequence[float] = (0.0, 0.0), step_s: float = PLANT_STEP_S,
                 counts_per_rev: int = ENCODER_COUNTS_PER_REV) -> None:
        self.robot = robot
        self.state = np.asarray(initial_state, dtype=float).reshape(1, 5).copy()
        self.disturbance = np.asarray(disturbance_Nm, dtype=float).reshape(1, 2)
        self.params = robot.as_vector().reshape(1, 5)
        self.step_s = step_s
        self.counts_per_rev = counts_per_rev
        self.wheel_angle_rad = np.zeros(2)
        self.time_s = 0.0

    def _wheel_rates(self, q: np.ndarray) -> np.ndarray:
        v, w = q[0, 3], q[0, 4]
        r, b = self.robot.wheel_radius_m, self.robot.half_track_m
        return np.array([(v + b * w) / r, (v - b * w) / r])

    def step(self, tau1_Nm: float, tau2_Nm: float) -> None:
        """Advance one step with the wheel torques held (right, left) [N m]."""
        u = np.array([[tau1_Nm + tau2_Nm, tau1_Nm - tau2_Nm]])
        q, h, d, p = self.state, self.step_s, self.disturbance, self.params
        self.time_s += h
        if not (u + d).any() and not q[0, 3:].any():
            return  # at rest with no net input: the state is exactly constant
        k1 = reduced_rhs(q, u, d, p)
        k2 = reduced_rhs(q + 0.5 * h * k1, u, d, p)
        k3 = reduced_rhs(q + 0.5 * h * k2, u, d, p)
        k4 = reduced_rhs(q + h * k3, u, d, p)
        new = q + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        # v and w are linear in time under held torques: the trapezoid is exact.
        self.wheel_angle_rad += 0.5 * h * (self._wheel_rates(q) + self._wheel_rates(new))
        self.state = new

    def encoder_counts(self) -> tuple[int, int]:
        """Right and left encoder counts (wrapped to int32)."""
        counts = np.floor(self.wheel_angle_rad * self.counts_per_rev / (2.0 * math.pi))
        return tuple(int((int(c) + 2**31) % 2**32 - 2**31) for c in counts)
