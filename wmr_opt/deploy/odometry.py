"""State estimate from wheel encoders for hardware-in-the-loop runs.

Dead reckoning gives the pose from the encoder increments (arc integration with the
nominal wheel radius and half-track). The speed and yaw rate over an interval are the
average rates; with the torques held over the interval (known from STATUS) the nominal
model's acceleration moves them to the interval's end. A one-period prediction with the
nominal model then gives the state at the instant the next command takes effect.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from wmr_opt.model.params import RobotParams
from wmr_opt.sim.kernel import numpy_functions


class EncoderOdometry:
    """Pose and rates of the robot from encoder counts.

    Parameters
    ----------
    nominal : RobotParams
        The controller's model (wheel radius, half-track, b1, b2).
    initial_state : sequence of float
        ``[x_m, y_m, phi_rad, v_mps, w_radps]`` at the first sample.
    counts_per_rev : int
        Encoder counts per wheel revolution.
    """

    def __init__(self, nominal: RobotParams, initial_state: Sequence[float],
                 counts_per_rev: int) -> None:
        self.nominal = nominal
        self.params = [float(x) for x in nominal.as_vector()]
        self.state = [float(x) for x in initial_state]
        self.m_per_count = 2.0 * math.pi * nominal.wheel_radius_m / counts_per_rev
        self._last: tuple[int, int] | None = None
        self._step = numpy_functions("nominal")[1]

    def update(self, enc1: int, enc2: int, dt_s: float, u: Sequence[float]) -> list[float]:
        """Fold in a new encoder sample taken ``dt_s`` after the previous one.

        Parameters
        ----------
        enc1, enc2 : int
            Right and left encoder counts.
        dt_s : float
            Time since the previous sample [s].
        u : sequence of float
            ``[u1, u2]`` applied over the interval [N m].

        Returns
        -------
        list of float
            The state estimate at this sample.
        """
        if self._last is None or dt_s <= 0.0:
            self._last = (enc1, enc2)
            return self.state
        d1 = ((enc1 - self._last[0] + 2**31) % 2**32 - 2**31) * self.m_per_count
        d2 = ((enc2 - self._last[1] + 2**31) % 2**32 - 2**31) * self.m_per_count
        self._last = (enc1, enc2)
        ds, dphi = 0.5 * (d1 + d2), (d1 - d2) / (2.0 * self.nominal.half_track_m)
        x, y, phi = self.state[0], self.state[1], self.state[2]
        mid = phi + 0.5 * dphi
        x, y, phi = x + ds * math.cos(mid), y + ds * math.sin(mid), phi + dphi
        v = ds / dt_s + 0.5 * dt_s * self.nominal.b1 * u[0]
        w = dphi / dt_s + 0.5 * dt_s * self.nominal.b2 * u[1]
        self.state = [x, y, phi, v, w]
        return self.state

    def predict(self, horizon_s: float, u: Sequence[float], step_s: float = 0.001,
                start: Sequence[float] | None = None) -> list[float]:
        """The nominal model's state ``horizon_s`` ahead with ``u`` held [SI].

        From ``start`` when given, else from the estimate at the last sample.
        """
        q = list(self.state if start is None else start)
        n = max(1, round(horizon_s / step_s))
        h = horizon_s / n
        zero = (0.0, 0.0)
        for _ in range(n):
            q = [float(v) for v in self._step(q, u, zero, zero, zero, self.params, h)]
        return q
