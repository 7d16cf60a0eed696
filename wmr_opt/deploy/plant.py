"""The robot behind the emulated board: the model integrated at 1 ms, read by encoders.

The reduced dynamics of :mod:`wmr_opt.model.dynamics` are stepped with classical RK4 under
the torques the firmware applies, by the same generated step function the simulator's NumPy
path uses (:func:`wmr_opt.sim.kernel.numpy_functions`, built from
:func:`~wmr_opt.model.dynamics.rk4_step_expr`; on scalars it costs ~15 us a step, so the
emulator keeps up with its 1 ms clock). The wheel angles follow from the forward speed and
yaw rate (rolling without slipping) and are quantised to encoder counts.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from wmr_opt.model.params import RobotParams
from wmr_opt.sim.kernel import numpy_functions

#: Encoder resolution of the emulated board [counts per wheel revolution] (e.g. a 512-line
#: quadrature encoder on the motor behind a 32:1 gearbox).
ENCODER_COUNTS_PER_REV = 65536
#: Integration step of the emulated plant [s].
PLANT_STEP_S = 0.001


class EncoderPlant:
    """The robot model with two wheel encoders.

    Parameters
    ----------
    robot : RobotParams
        The true plant.
    initial_state : sequence of float
        ``[x_m, y_m, phi_rad, v_mps, w_radps]``; :attr:`state` is kept as this list.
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
        self.state = [float(x) for x in np.asarray(initial_state, dtype=float).reshape(5)]
        self.disturbance = [float(x) for x in np.asarray(disturbance_Nm, dtype=float)]
        self.params = [float(x) for x in robot.as_vector()]
        self.step_s = step_s
        self.counts_per_rev = counts_per_rev
        self.wheel_angle_rad = [0.0, 0.0]
        self._step = numpy_functions("nominal")[1]

    def step(self, tau1_Nm: float, tau2_Nm: float) -> None:
        """Advance one step with the wheel torques held (right, left) [N m]."""
        u = (tau1_Nm + tau2_Nm, tau1_Nm - tau2_Nm)
        q, h, d = self.state, self.step_s, self.disturbance
        if u[0] + d[0] == 0.0 and u[1] + d[1] == 0.0 and q[3] == 0.0 and q[4] == 0.0:
            return  # at rest with no net input: the state is exactly constant
        new = [float(x) for x in self._step(q, u, d, d, d, self.params, h)]
        # v and w are linear in time under held torques: the trapezoid is exact.
        r, b = self.robot.wheel_radius_m, self.robot.half_track_m
        v, w = 0.5 * (q[3] + new[3]), 0.5 * (q[4] + new[4])
        self.wheel_angle_rad[0] += h * (v + b * w) / r
        self.wheel_angle_rad[1] += h * (v - b * w) / r
        self.state = new

    def encoder_counts(self) -> tuple[int, int]:
        """Right and left encoder counts (wrapped to int32)."""
        scale = self.counts_per_rev / (2.0 * math.pi)
        counts = (math.floor(a * scale) for a in self.wheel_angle_rad)
        return tuple((c + 2**31) % 2**32 - 2**31 for c in counts)
