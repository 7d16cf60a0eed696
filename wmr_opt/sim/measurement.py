"""``[measurement]``: how the controller sees the robot — camera, latency, noise, encoders.

The ideal loop (``camera_rate_hz = 0``, the default) gives the law the true state at every
control instant. With a camera, frame ``k`` is exposed at ``t_k = k / camera_rate_hz`` and
reaches the estimator at ``t_k + latency_s``; both times are rounded to the control period
(the kernel's tick), so a latency that is not a multiple of it is rounded to the nearest
one (docs/camera_loop.md). Each frame measures the pose ``(x, y, phi)`` with Gaussian
noise — a constant position standard deviation, or one that varies over the floor as the
calibration predicts for a given pixel noise — and is lost with ``frame_drop_probability``.
Wheel encoders count ``encoder_counts_per_rev`` per wheel revolution, read every control
period. The noise of each sample is drawn from its own stream (a counter-based hash of
``seed``, the sample's seed and the frame), so results do not depend on batch size, thread
count or the order of samples.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wmr_opt.config import check_fields, key
from wmr_opt.errors import ConfigError

logger = logging.getLogger(__name__)

#: The word ``position_noise_mm`` takes instead of a number.
FROM_CALIBRATION = "calibration"


@dataclass(frozen=True)
class MeasurementModel:
    """``[measurement]``: camera, latency, noise and encoders of the loop.

    Parameters
    ----------
    camera_rate_hz : float
        Frames per second; 0: the law sees the true state every control period.
    latency_s : float
        Frame exposure to torque applied [s] (rounded to the control period).
    position_noise_mm : float or str
        Standard deviation of each camera position coordinate [mm], or ``"calibration"``:
        the floor-position covariance of ``calibration`` for ``pixel_noise_px``.
    calibration : str
        Calibration file (``wmr-opt calibrate --out``) for ``"calibration"`` noise; a
        relative path is taken from the scenario file's folder.
    pixel_noise_px : float
        Detection noise of the robot's marker in each pixel coordinate [px].
    heading_noise_deg : float
        Standard deviation of the camera heading [deg].
    frame_drop_probability : float
        Probability that a frame is lost.
    encoder_counts_per_rev : int
        Encoder counts per wheel revolution; 0: no encoders.
    seed : int
        Seed of the measurement noise.
    """

    camera_rate_hz: float = key(0.0, "number", unit="Hz", minimum=0,
                                help="camera frames per second; 0: the law sees the true "
                                     "state every control period")
    latency_s: float = key(0.0, "number", unit="s", minimum=0,
                           help="frame exposure to torque applied (rounded to the control "
                                "period)")
    position_noise_mm: float | str = key(
        0.0, "number_or_choice", unit="mm", minimum=0, choices=(FROM_CALIBRATION,),
        help="std of each camera position coordinate, or from the calibration file")
    calibration: str = key("", "string", help="calibration file for \"calibration\" noise "
                                              "(relative to the scenario file)")
    pixel_noise_px: float = key(0.5, "number", unit="px", minimum=0,
                                help="marker detection noise per pixel coordinate")
    heading_noise_deg: float = key(0.0, "number", unit="deg", minimum=0,
                                   help="std of the camera heading")
    frame_drop_probability: float = key(0.0, "number", minimum=0, maximum=1,
                                        maximum_exclusive=True,
                                        help="probability that a frame is lost")
    encoder_counts_per_rev: int = key(0, "integer", minimum=0,
                                      help="encoder counts per wheel revolution; 0: none")
    seed: int = key(0, "integer", minimum=0, help="seed of the measurement noise")

    def __post_init__(self) -> None:
        check_fields(self, "measurement")
        if self.position_noise_mm == FROM_CALIBRATION and not self.calibration:
            raise ConfigError('measurement.calibration: expected a calibration file when '
                              'measurement.position_noise_mm = "calibration"')

    @property
    def camera(self) -> bool:
        """True when the law sees the robot through the camera (``camera_rate_hz > 0``)."""
        return self.camera_rate_hz > 0

    @property
    def heading_noise_rad(self) -> float:
        """Standard deviation of the camera heading [rad]."""
        return math.radians(self.heading_noise_deg)


@dataclass(frozen=True)
class NoiseGrid:
    """Camera position noise over the floor: Cholesky factors on a regular grid.

    The standard normal pair ``n`` becomes the position error ``L n`` [m] with
    ``L = [[l11, 0], [l21, l22]]`` interpolated bilinearly at the robot's true position
    (clamped to the grid's edge outside it). A constant noise is a 1 x 1 grid.

    Attributes
    ----------
    origin_m : tuple of float
        Floor position of node (0, 0) [m].
    spacing_m : tuple of float
        Node spacing in x and y [m].
    factors_m : numpy.ndarray
        Shape ``(ny, nx, 3)``: ``l11, l21, l22`` at each node [m].
    in_view : float
        Fraction of the nodes inside the calibrated image (1 for a constant noise);
        outside it the map extrapolates the lens model.
    """

    origin_m: tuple[float, float]
    spacing_m: tuple[float, float]
    factors_m: np.ndarray
    in_view: float = 1.0

    @classmethod
    def constant(cls, std_m: float) -> NoiseGrid:
        """The same isotropic noise everywhere: ``std_m`` per coordinate [m]."""
        return cls((0.0, 0.0), (1.0, 1.0), np.array([[[std_m, 0.0, std_m]]]))

    def header(self) -> list[float]:
        """``[x0_m, y0_m, dx_m, dy_m, nx, ny]`` as the kernel reads it."""
        ny, nx, _ = self.factors_m.shape
        return [*self.origin_m, *self.spacing_m, float(nx), float(ny)]

    def typical_std_m(self) -> float:
        """RMS over the grid of the per-coordinate standard deviation [m]."""
        f = self.factors_m
        var = 0.5 * (f[..., 0] ** 2 + f[..., 1] ** 2 + f[..., 2] ** 2)
        return float(np.sqrt(np.mean(var)))


def noise_grid(model: MeasurementModel, bounds_m: tuple[float, float, float, float],
               base_dir: Path | None = None, cells: int = 24) -> NoiseGrid:
    """The camera's position noise over the workspace ``bounds_m = (x0, y0, x1, y1)`` [m].

    A number gives a constant grid; ``"calibration"`` propagates ``pixel_noise_px``
    through the calibration's pixel-to-floor map at each node (the calibration's own
    parameter error is a fixed bias, not frame noise, and is left out). The floor frame
    of the calibration (mm) is taken as the robot's frame (m).
    """
    if model.position_noise_mm != FROM_CALIBRATION:
        return NoiseGrid.constant(float(model.position_noise_mm) * 1e-3)
    from wmr_opt.vision.floor_noise import floor_noise_factors_mm, in_view_fraction

    path = Path(model.calibration)
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    x0, y0, x1, y1 = bounds_m
    xs = np.linspace(x0, x1, cells + 1)
    ys = np.linspace(y0, y1, cells + 1)
    factors = floor_noise_factors_mm(path, xs * 1e3, ys * 1e3, model.pixel_noise_px) * 1e-3
    seen = in_view_fraction(path, xs * 1e3, ys * 1e3)
    if seen < 1.0:
        logger.warning("measurement.calibration: the camera of %s images only %.0f %% of the "
                       "workspace (%.2f..%.2f m x %.2f..%.2f m); elsewhere the noise map "
                       "extrapolates its lens model", path, 100 * seen, x0, x1, y0, y1)
    return NoiseGrid((x0, y0), (xs[1] - xs[0], ys[1] - ys[0]), factors, seen)


def describe_loop(record: dict) -> str:
    """One line naming a run's loop, from :meth:`Scenario.measurement_record`.

    Parameters
    ----------
    record : dict
        ``model`` (``"ideal"`` or ``"camera"``) and, for the camera, ``camera_rate_hz``,
        ``latency_s``, ``position_noise_rms_mm``, ``estimator`` and ``predict``.

    Returns
    -------
    str
    """
    if record["model"] == "ideal":
        return "ideal loop (the law sees the true state every control period)"
    return (f"camera loop: {record['camera_rate_hz']:g} Hz, {1e3 * record['latency_s']:g} ms "
            f"latency, {record['position_noise_rms_mm']:.3g} mm position noise (RMS), "
            f"estimator {record['estimator']}{' + predict' if record['predict'] else ''}")
