"""Physical parameters of the robot and the box of their uncertainty (SI units).

The defaults are the paper's values read as ``docs/equations.md`` §1c says.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from wmr_opt.config import check_fields, key
from wmr_opt.errors import ConfigError

#: Order of the physical parameters in every parameter vector of this package.
PARAMETER_NAMES = ("mass_kg", "yaw_inertia_kgm2", "wheel_radius_m", "half_track_m",
                   "wheel_inertia_kgm2")


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of the differential-drive robot, SI units.

    Parameters
    ----------
    mass_kg : float
        Total mass m [kg]. Paper: 20.6 kg.
    yaw_inertia_kgm2 : float
        Total yaw inertia I about the vertical axis through the axle midpoint [kg m^2]
        (including the wheels' inertia about their diameters). The paper prints
        "2 Kgmm^2"; read as 2.0 kg m^2 (docs/equations.md §1c: 2 kg mm^2 is absurd for a
        20 kg robot).
    wheel_radius_m : float
        Wheel radius r [m]. Paper: 110 mm.
    half_track_m : float
        Half the wheel separation, b [m]. The paper's "R = 200 mm" is read as b (an
        assumption; if it is the full track, b = 0.1 m).
    wheel_inertia_kgm2 : float
        Spin inertia of one wheel about its axle, Iw [kg m^2]. Not given in the paper;
        0 by default (a 1 kg disc, 0.006 kg m^2, changes the settling time by < 1 %).

    Notes
    -----
    The model assumes the centre of mass on the axle, rolling without slipping and no
    side slip (docs/equations.md §1).
    """

    mass_kg: float = key(20.6, "number", unit="kg", minimum=0, exclusive=True,
                         help="total mass m")
    yaw_inertia_kgm2: float = key(2.0, "number", unit="kg m^2", minimum=0, exclusive=True,
                                  help="yaw inertia I about the axle midpoint")
    wheel_radius_m: float = key(0.110, "number", unit="m", minimum=0, exclusive=True,
                                help="wheel radius r")
    half_track_m: float = key(0.200, "number", unit="m", minimum=0, exclusive=True,
                              help="half the wheel separation b")
    wheel_inertia_kgm2: float = key(0.0, "number", unit="kg m^2", minimum=0,
                                    help="spin inertia Iw of one wheel")

    def __post_init__(self) -> None:
        check_fields(self, "robot")
        with np.errstate(all="ignore"):
            gains = np.array([b1_of(*self.as_vector()), b2_of(*self.as_vector())])
            inverse = 1.0 / gains
        if not (np.all(np.isfinite(gains)) and np.all(np.isfinite(inverse))
                and np.all(gains > 0)):
            raise ConfigError(
                f"robot: the input gains b1 = {gains[0]:.3g} m/s^2 per N m and b2 = "
                f"{gains[1]:.3g} rad/s^2 per N m are not finite and positive: expected "
                f"mass_kg, yaw_inertia_kgm2, wheel_radius_m and half_track_m of physical "
                f"size, got {self}")

    def as_vector(self) -> np.ndarray:
        """The parameters as a vector in :data:`PARAMETER_NAMES` order."""
        return np.array([getattr(self, n) for n in PARAMETER_NAMES])

    @property
    def b1(self) -> float:
        """Speed gain ``b1 = 1 / (r (m + 2 Iw / r^2))`` [m/s^2 per N m] (docs/equations.md §1a)."""
        return float(b1_of(*self.as_vector()))

    @property
    def b2(self) -> float:
        """Yaw gain ``b2 = b r / (I r^2 + 2 Iw b^2)`` [rad/s^2 per N m] (docs/equations.md §1a)."""
        return float(b2_of(*self.as_vector()))

    @property
    def beta1(self) -> float:
        """``beta1 = 1 / b1`` [N m s^2/m]."""
        return 1.0 / self.b1

    @property
    def beta2(self) -> float:
        """``beta2 = 1 / b2`` [N m s^2/rad]."""
        return 1.0 / self.b2


def b1_of(m, I, r, b, Iw):  # noqa: ANN001, ANN201 - works on floats, arrays and CasADi
    """``b1 = 1 / (r (m + 2 Iw / r^2))`` for scalars, arrays or CasADi expressions."""
    return 1.0 / (r * (m + 2.0 * Iw / r**2))


def b2_of(m, I, r, b, Iw):  # noqa: ANN001, ANN201
    """``b2 = b r / (I r^2 + 2 Iw b^2)`` for scalars, arrays or CasADi expressions."""
    return b * r / (I * r**2 + 2.0 * Iw * b**2)


@dataclass(frozen=True)
class PlantBatch:
    """N plants: one row per sample, batch dimension first.

    Attributes
    ----------
    params : numpy.ndarray
        Shape ``(N, 5)``: physical parameters in :data:`PARAMETER_NAMES` order (SI).
    disturbance_Nm : numpy.ndarray
        Shape ``(N, 2)``: constant input disturbances d1, d2 [N m].
    """

    params: np.ndarray
    disturbance_Nm: np.ndarray

    def __len__(self) -> int:
        return int(self.params.shape[0])

    @classmethod
    def single(cls, robot: RobotParams, disturbance_Nm: tuple[float, float] = (0.0, 0.0)
               ) -> PlantBatch:
        """A batch of one plant."""
        return cls(robot.as_vector()[None, :], np.asarray(disturbance_Nm, float)[None, :])

    def concat(self, other: PlantBatch) -> PlantBatch:
        """Concatenate: the samples of ``self`` followed by those of ``other``."""
        return PlantBatch(np.vstack([self.params, other.params]),
                          np.vstack([self.disturbance_Nm, other.disturbance_Nm]))


@dataclass(frozen=True)
class UncertaintyBox:
    """Bounds on the plant parameters and input disturbances.

    Parameters
    ----------
    mass : float
        Relative half-width of the mass interval (0.2 = ±20 %).
    yaw_inertia : float
        Relative half-width of the yaw-inertia interval.
    wheel_radius : float
        Relative half-width of the wheel-radius interval.
    half_track : float
        Relative half-width of the half-track interval.
    d_max_Nm : tuple of float
        Bounds |d1| <= d_max[0], |d2| <= d_max[1] on the input disturbances [N m].
    """

    mass: float = key(0.2, "number", minimum=0, maximum=1, maximum_exclusive=True,
                      help="relative half-width of the mass interval (0.2 = ±20 %)")
    yaw_inertia: float = key(0.2, "number", minimum=0, maximum=1, maximum_exclusive=True,
                             help="relative half-width of the yaw-inertia interval")
    wheel_radius: float = key(0.02, "number", minimum=0, maximum=1, maximum_exclusive=True,
                              help="relative half-width of the wheel-radius interval")
    half_track: float = key(0.02, "number", minimum=0, maximum=1, maximum_exclusive=True,
                            help="relative half-width of the half-track interval")
    d_max_Nm: tuple[float, float] = key((0.5, 0.5), "vector", length=2, unit="N m", minimum=0,
                                        help="bounds on the magnitudes of the input "
                                             "disturbances d1, d2")

    def __post_init__(self) -> None:
        check_fields(self, "uncertainty")

    @property
    def relative_half_widths(self) -> np.ndarray:
        """Half-widths in :data:`PARAMETER_NAMES` order (the wheel inertia is exact)."""
        return np.array([self.mass, self.yaw_inertia, self.wheel_radius, self.half_track, 0.0])

    def _interval(self, nominal: RobotParams) -> tuple[np.ndarray, np.ndarray]:
        nom = nominal.as_vector()
        w = self.relative_half_widths
        return nom * (1.0 - w), nom * (1.0 + w)

    def vertices(self, nominal: RobotParams) -> PlantBatch:
        """All 2^k corners of the box (k = number of quantities with non-zero width).

        The physical parameters and the disturbance signs are both corners: with all
        four parameter widths and both disturbance bounds non-zero, that is 64 plants.
        """
        lo, hi = self._interval(nominal)
        axes: list[tuple[float, ...]] = []
        for j in range(5):
            axes.append((lo[j], hi[j]) if hi[j] > lo[j] else (lo[j],))
        d_axes = [(-d, d) if d > 0 else (0.0,) for d in self.d_max_Nm]
        corners = list(itertools.product(*axes, *d_axes))
        arr = np.array(corners, dtype=float)
        return PlantBatch(arr[:, :5].copy(), arr[:, 5:].copy())

    def sample(self, n: int, rng: np.random.Generator, nominal: RobotParams) -> PlantBatch:
        """``n`` plants drawn uniformly from the box (parameters and constant disturbances)."""
        lo, hi = self._interval(nominal)
        params = rng.uniform(lo, hi, size=(n, 5))
        dmax = np.asarray(self.d_max_Nm)
        dist = rng.uniform(-dmax, dmax, size=(n, 2))
        return PlantBatch(params, dist)

    def controller_bounds(self, nominal: RobotParams) -> tuple[np.ndarray, np.ndarray]:
        """Nominal ``beta_hat`` and the bound ``beta_max >= |beta - beta_hat|`` over the box.

        ``beta1 = 1/b1`` and ``beta2 = 1/b2`` are monotone in each parameter, so their
        extremes over the box are attained at its corners.

        Returns
        -------
        beta_hat, beta_max : numpy.ndarray
            Each of shape (2,) [N m s^2/m, N m s^2/rad].
        """
        beta_hat = np.array([nominal.beta1, nominal.beta2])
        corners = self.vertices(nominal).params.T
        beta = np.stack([1.0 / b1_of(*corners), 1.0 / b2_of(*corners)])
        beta_max = np.max(np.abs(beta - beta_hat[:, None]), axis=1)
        return beta_hat, beta_max
