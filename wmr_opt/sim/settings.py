"""The run tables of a scenario, each declared once as a dataclass of config keys.

``[initial]``, ``[disturbance]``, ``[simulation]`` and ``[samples]``.

The declarations (:func:`wmr_opt.config.key`) give the strict reader, the checks of values
built in Python, the resolved dump and the README's key table. Degrees appear only in
keys ending ``_deg``; the methods return SI values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wmr_opt.config import check_fields, key


@dataclass(frozen=True)
class InitialState:
    """``[initial]``: the robot's state at t = 0.

    Parameters
    ----------
    position_m : tuple of float
        Position x, y [m].
    heading_deg : float
        Heading phi [deg].
    speed_mps : float
        Forward speed v [m/s].
    yaw_rate_radps : float
        Yaw rate w [rad/s].
    """

    position_m: tuple[float, float] = key((0.28, 0.395), "vector", length=2, unit="m",
                                          help="position x, y")
    heading_deg: float = key(5.0, "number", unit="deg", help="heading phi")
    speed_mps: float = key(0.0, "number", unit="m/s", help="forward speed v")
    yaw_rate_radps: float = key(0.0, "number", unit="rad/s", help="yaw rate w")

    def __post_init__(self) -> None:
        check_fields(self, "initial")

    def state(self) -> np.ndarray:
        """The state vector ``[x_m, y_m, phi_rad, v_mps, w_radps]`` (SI)."""
        return np.array([self.position_m[0], self.position_m[1],
                         math.radians(self.heading_deg), self.speed_mps, self.yaw_rate_radps])


@dataclass(frozen=True)
class Disturbance:
    """``[disturbance]``: the input disturbance ``d(t) = constant + amplitude sin(2 pi f t)``.

    Parameters
    ----------
    constant_Nm : tuple of float
        Constant part d1, d2 of the first sample [N m].
    amplitude_Nm : tuple of float
        Amplitude of the sinusoid [N m].
    frequency_hz : float
        Its frequency f [Hz].
    """

    constant_Nm: tuple[float, float] = key((0.0, 0.0), "vector", length=2, unit="N m",
                                           help="constant disturbance d1, d2 (first sample)")
    amplitude_Nm: tuple[float, float] = key((0.0, 0.0), "vector", length=2, unit="N m",
                                            minimum=0, help="amplitude of the sinusoid")
    frequency_hz: float = key(0.0, "number", unit="Hz", minimum=0,
                              help="frequency of the sinusoid")

    def __post_init__(self) -> None:
        check_fields(self, "disturbance")


@dataclass(frozen=True)
class SimulationSettings:
    """``[simulation]``: length, integration step and metric window of a run.

    Parameters
    ----------
    duration_s : float
        Simulated time [s].
    step_s : float
        RK4 step of the plant [s]; must divide the control period.
    rms_after_s : float
        Start of the window of the RMS and maximum error [s].
    error_bound_m : float
        A sample whose position error exceeds this [m] is marked diverged and stopped.
    """

    duration_s: float = key(20.0, "number", unit="s", minimum=0, exclusive=True,
                            help="simulated time")
    step_s: float = key(0.001, "number", unit="s", minimum=0, exclusive=True,
                        help="RK4 step of the plant; must divide the control period")
    rms_after_s: float = key(5.0, "number", unit="s", minimum=0,
                             help="start of the window of the RMS and maximum error")
    error_bound_m: float = key(5.0, "number", unit="m", minimum=0, exclusive=True,
                               help="a sample beyond this error is marked diverged and "
                                    "stopped")

    def __post_init__(self) -> None:
        check_fields(self, "simulation")


@dataclass(frozen=True)
class Samples:
    """``[samples]``: how many closed loops one scenario runs.

    Parameters
    ----------
    count : int
        Number of samples; more than one draws plants and constant disturbances uniformly
        from the box, the first sample being the scenario's own.
    seed : int
        Seed of the draw.
    """

    count: int = key(1, "integer", minimum=1,
                     help="samples; more than one draws plants from the box (the first is "
                          "the scenario's own)")
    seed: int = key(0, "integer", minimum=0, help="seed of the sample draw")

    def __post_init__(self) -> None:
        check_fields(self, "samples")
