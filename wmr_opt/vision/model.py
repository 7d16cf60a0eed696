"""The calibrated camera: parameters, projection world -> pixel, error statistics, TOML I/O."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from wmr_opt.config import REQUIRED, Table, key, load_toml, read_table, toml_value
from wmr_opt.errors import CalibrationError, ConfigError
from wmr_opt.vision.sensor import (
    CameraConstants,
    distort,
    pixel_to_sensor,
    rotation_from_rpy,
    rpy_from_rotation,
    sensor_to_pixel,
    undistort,
)

logger = logging.getLogger(__name__)

#: Order of the parameters in a covariance matrix (a calibration keeps the free subset).
PARAMETER_NAMES = ("Rx_rad", "Ry_rad", "Rz_rad", "Tx_mm", "Ty_mm", "Tz_mm", "f_mm",
                   "kappa1_per_mm2", "kappa2_per_mm4", "Cx_px", "Cy_px")

#: Huber threshold in units of the per-axis noise scale.
HUBER_DELTA = 1.345
#: Rejection threshold in units of the per-axis noise scale.
REJECT_SIGMA = 3.0
#: Median of the Euclidean norm of a 2-D standard normal vector (Rayleigh median).
RAYLEIGH_MEDIAN = math.sqrt(2.0 * math.log(2.0))


def robust_weights(errors_px: np.ndarray, robust: str) -> np.ndarray:
    """Point weights from per-point Euclidean image errors [px].

    The per-axis noise scale is estimated robustly as ``median(e) / 1.1774`` (the median of
    a Rayleigh variable). ``"huber"``: ``w = min(1, 1.345 sigma / e)`` (iteratively
    re-weighted least squares of the Huber loss); ``"3sigma"``: ``w = 1`` for
    ``e <= 3 sigma``, else 0.
    """
    sigma = max(float(np.median(errors_px)) / RAYLEIGH_MEDIAN, 1e-12)
    if robust == "huber":
        return np.minimum(1.0, HUBER_DELTA * sigma / np.maximum(errors_px, 1e-300))
    if robust == "3sigma":
        return (errors_px <= REJECT_SIGMA * sigma).astype(float)
    raise CalibrationError(f"robust: expected 'none', 'huber' or '3sigma', got {robust!r}")


@dataclass(frozen=True)
class CalibrationKeys:
    """The ``[calibration]`` table of a calibration file (:meth:`Calibration.save`).

    Attributes
    ----------
    f_mm, kappa1_per_mm2, kappa2_per_mm4, Cx_px, Cy_px, sx, T_mm, R : see their ``help``
        Each field is a :func:`~wmr_opt.config.key`; its type, unit, default and
        meaning are in its declaration and in ``docs/file_keys.md``.
    """

    f_mm: float = key(REQUIRED, "number", unit="mm", minimum=0.0, exclusive=True,
                      help="effective focal length")
    kappa1_per_mm2: float = key(REQUIRED, "number", unit="1/mm^2",
                                help="first radial distortion coefficient")
    kappa2_per_mm4: float = key(REQUIRED, "number", unit="1/mm^4",
                                help="second radial distortion coefficient")
    Cx_px: float = key(REQUIRED, "number", unit="px", help="image centre, X")
    Cy_px: float = key(REQUIRED, "number", unit="px", help="image centre, Y")
    sx: float = key(REQUIRED, "number", minimum=0.0, exclusive=True,
                    help="horizontal scale factor")
    T_mm: tuple[float, float, float] = key(REQUIRED, "vector", length=3, unit="mm",
                                           help="translation (camera = R world + T)")
    R: tuple[tuple[float, ...], ...] = key(REQUIRED, "matrix", rows=3, length=3,
                                           help="rotation matrix (camera = R world + T)")


@dataclass(frozen=True)
class DiagnosticsKeys:
    """The ``[diagnostics]`` table of a calibration file (what :class:`Diagnostics` saves).

    Attributes
    ----------
    method, parameter_names, covariance, corr_f_Tz, condition_number, tilt_deg, degenerate,
    warnings : see their ``help``
        Each field is a :func:`~wmr_opt.config.key`; its type, unit, default and
        meaning are in its declaration and in ``docs/file_keys.md``.
    """

    method: str = key("unknown", "string",
                      help='"basic", "full", "fixed-f" or "homography"')
    parameter_names: tuple[str, ...] = key((), "strings",
                                           help="names of the free parameters")
    covariance: tuple[tuple[float, ...], ...] = key(
        (), "matrix", finite=False,
        help="parameter covariance, one row and column per parameter_names entry")
    corr_f_Tz: float = key(math.nan, "number", finite=False,
                           help="correlation of f and Tz (nan if either was held fixed)")
    condition_number: float = key(math.nan, "number", finite=False,
                                  help="condition number of J^T J, columns scaled")
    tilt_deg: float = key(math.nan, "number", unit="deg", finite=False,
                          help="angle between the optical axis and the target's normal")
    degenerate: bool = key(False, "boolean",
                           help="f and Tz are not separately observable")
    warnings: tuple[str, ...] = key((), "strings", help="warnings of the calibration")


def read_diagnostics(table: Table, *, method: str = "unknown",
                     homography: bool = False) -> Diagnostics:
    """The :class:`Diagnostics` of a calibration file's ``[diagnostics]`` table.

    Parameters
    ----------
    table : Table
        The table (errors name ``diagnostics.<key>``).
    method : str
        The method when the table gives none.
    homography : bool
        The homography fallback's diagnostics: degenerate, with no f-Tz correlation.

    Returns
    -------
    Diagnostics

    Raises
    ------
    ConfigError
        Naming the key; a covariance of another size than ``parameter_names``.
    """
    d = read_table(DiagnosticsKeys, table, base=DiagnosticsKeys(method=method))
    n = len(d.parameter_names)
    if len(d.covariance) != n:  # square, as read
        raise ConfigError(f"{table.path}.covariance: expected a {n} x {n} matrix (one row "
                          f"and column per {table.path}.parameter_names entry), got "
                          f"{len(d.covariance)} rows")
    cov = np.array(d.covariance, dtype=float).reshape(n, n)
    return Diagnostics(d.parameter_names, cov, math.nan if homography else d.corr_f_Tz,
                       d.condition_number, d.tilt_deg, homography or d.degenerate,
                       d.warnings, np.ones(0, bool), d.method)


@dataclass(frozen=True)
class ErrorStats:
    """Willson's error statistics of the per-point Euclidean image error [px].

    Parameters
    ----------
    mean_px, max_px : float
        Mean and largest per-point error [px].
    std_px : float
        Standard deviation with the ``n - 1`` divisor, as Willson's ``cal_eval.c`` [px].
    sse_px2 : float
        Sum of squared errors [px^2].
    rms_px : float
        ``sqrt(sse / n)`` [px].
    """

    mean_px: float
    std_px: float
    max_px: float
    sse_px2: float
    rms_px: float

    @classmethod
    def from_errors(cls, errors_px: np.ndarray) -> ErrorStats:
        """Statistics of per-point errors ``errors_px`` (shape (N,)) [px]."""
        e = np.asarray(errors_px, dtype=float)
        n = e.size
        mean = float(e.mean())
        std = float(math.sqrt(np.sum((e - mean) ** 2) / (n - 1))) if n > 1 else 0.0
        sse = float(np.sum(e * e))
        return cls(mean, std, float(e.max()), sse, math.sqrt(sse / n))

    def as_dict(self) -> dict:
        """JSON-ready dict."""
        return {"mean_px": self.mean_px, "std_px": self.std_px, "max_px": self.max_px,
                "sse_px2": self.sse_px2, "rms_px": self.rms_px}


@dataclass(frozen=True)
class Diagnostics:
    """How well the calibration determined its parameters.

    Parameters
    ----------
    parameter_names : tuple of str
        Names (from :data:`PARAMETER_NAMES`) of the free parameters of ``covariance``.
    covariance : ndarray, shape (p, p)
        Parameter covariance, ``s^2 (J^T J)^-1`` with ``s^2 = SSE / (2n - p)``.
    corr_f_Tz : float
        Correlation of f and Tz (NaN if either was held fixed).
    condition_number : float
        Condition number of ``J^T J`` with columns scaled to unit norm.
    tilt_deg : float
        Angle between the optical axis and the target plane's normal [deg].
    degenerate : bool
        True if f and Tz are not separately observable (tilt < 15 deg or |corr| > 0.999).
    warnings : tuple of str
        Human-readable warnings (degeneracy, origin shift, rejected points, ...).
    inliers : ndarray of bool, shape (N,)
        Points used in the final fit (all unless robust rejection was asked).
    method : str
        ``"basic"``, ``"full"``, ``"fixed-f"`` or ``"homography"``.
    """

    parameter_names: tuple[str, ...]
    covariance: np.ndarray
    corr_f_Tz: float
    condition_number: float
    tilt_deg: float
    degenerate: bool
    warnings: tuple[str, ...]
    inliers: np.ndarray
    method: str

    def std(self, name: str) -> float:
        """One-sigma of parameter ``name`` (0 if it was held fixed)."""
        if name not in self.parameter_names:
            return 0.0
        i = self.parameter_names.index(name)
        return float(math.sqrt(max(self.covariance[i, i], 0.0)))


@dataclass(frozen=True)
class Calibration:
    """A calibrated Tsai camera: intrinsics, pose and (optionally) diagnostics.

    Parameters
    ----------
    camera : CameraConstants
    R : ndarray, shape (3, 3)
        Rotation world -> camera.
    T_mm : ndarray, shape (3,)
        Translation [mm]; camera = R world + T.
    f_mm : float
        Effective focal length [mm].
    kappa1_per_mm2, kappa2_per_mm4 : float
        Radial distortion coefficients.
    Cx_px, Cy_px : float
        Image centre [px].
    sx : float
        Horizontal scale factor.
    diagnostics : Diagnostics or None
    """

    camera: CameraConstants
    R: np.ndarray
    T_mm: np.ndarray
    f_mm: float
    kappa1_per_mm2: float
    kappa2_per_mm4: float
    Cx_px: float
    Cy_px: float
    sx: float = 1.0
    diagnostics: Diagnostics | None = field(default=None, compare=False)

    # ------------------------------------------------------------------ geometry
    @property
    def rpy_rad(self) -> tuple[float, float, float]:
        """``(Rx, Ry, Rz)`` [rad] of ``R``."""
        return rpy_from_rotation(self.R)

    @property
    def parameter_vector(self) -> np.ndarray:
        """Values in the order of :data:`PARAMETER_NAMES`."""
        rx, ry, rz = self.rpy_rad
        return np.array([rx, ry, rz, *self.T_mm, self.f_mm, self.kappa1_per_mm2,
                         self.kappa2_per_mm4, self.Cx_px, self.Cy_px], dtype=float)

    @classmethod
    def from_parameter_vector(cls, camera: CameraConstants, x: np.ndarray, sx: float = 1.0,
                              diagnostics: Diagnostics | None = None) -> Calibration:
        """Inverse of :attr:`parameter_vector`."""
        x = np.asarray(x, dtype=float)
        return cls(camera, rotation_from_rpy(*x[0:3]), x[3:6].copy(), float(x[6]),
                   float(x[7]), float(x[8]), float(x[9]), float(x[10]), sx, diagnostics)

    def with_diagnostics(self, diagnostics: Diagnostics) -> Calibration:
        """Copy with ``diagnostics`` attached."""
        return replace(self, diagnostics=diagnostics)

    @property
    def camera_centre_mm(self) -> np.ndarray:
        """Optical centre in world coordinates, ``-R^T T`` [mm]."""
        return -self.R.T @ self.T_mm

    def world_to_camera(self, world_mm: np.ndarray) -> np.ndarray:
        """``R p + T`` for points ``world_mm`` of shape (N, 3) [mm]."""
        return np.asarray(world_mm, dtype=float) @ self.R.T + self.T_mm

    def world_to_undistorted_sensor(self, world_mm: np.ndarray) -> np.ndarray:
        """Perspective projection ``f (x, y) / z`` [mm], shape (N, 2)."""
        cam = self.world_to_camera(world_mm)
        return self.f_mm * cam[:, :2] / cam[:, 2:3]

    def world_to_pixel(self, world_mm: np.ndarray) -> np.ndarray:
        """Distorted frame-buffer pixel of world points (N, 3) [mm] -> (N, 2) [px]."""
        sensor_u = self.world_to_undistorted_sensor(world_mm)
        sensor_d = distort(sensor_u, self.kappa1_per_mm2, self.kappa2_per_mm4)
        return sensor_to_pixel(sensor_d, self.camera, self.Cx_px, self.Cy_px, self.sx)

    def pixel_to_undistorted_sensor(self, pixels_px: np.ndarray) -> np.ndarray:
        """Measured pixels (N, 2) to undistorted sensor coordinates [mm]."""
        sensor_d = pixel_to_sensor(pixels_px, self.camera, self.Cx_px, self.Cy_px, self.sx)
        return undistort(sensor_d, self.kappa1_per_mm2, self.kappa2_per_mm4)

    # ------------------------------------------------------------------ errors
    def distorted_errors_px(self, world_mm: np.ndarray, pixels_px: np.ndarray) -> np.ndarray:
        """Per-point Euclidean distance predicted vs measured distorted pixel [px]."""
        return np.hypot(*(self.world_to_pixel(world_mm) - pixels_px).T)

    def undistorted_errors_px(self, world_mm: np.ndarray, pixels_px: np.ndarray) -> np.ndarray:
        """Per-point error in undistorted image coordinates [px] (Willson's definition)."""
        predicted = sensor_to_pixel(self.world_to_undistorted_sensor(world_mm), self.camera,
                                    self.Cx_px, self.Cy_px, self.sx)
        measured = sensor_to_pixel(self.pixel_to_undistorted_sensor(pixels_px), self.camera,
                                   self.Cx_px, self.Cy_px, self.sx)
        return np.hypot(*(predicted - measured).T)

    def error_stats(self, world_mm: np.ndarray, pixels_px: np.ndarray
                    ) -> tuple[ErrorStats, ErrorStats]:
        """``(distorted, undistorted)`` image-plane error statistics [px]."""
        return (ErrorStats.from_errors(self.distorted_errors_px(world_mm, pixels_px)),
                ErrorStats.from_errors(self.undistorted_errors_px(world_mm, pixels_px)))

    # ------------------------------------------------------------------ I/O
    def to_toml(self) -> str:
        """The calibration as TOML text (camera constants, parameters, covariance)."""
        lines = ["# wmr_opt camera calibration (Tsai model); camera = R world + T", "",
                 "[camera]"]
        for name, value in self.camera.as_dict().items():
            lines.append(f"{name} = {toml_value(value)}")
        lines += ["", "[calibration]",
                  f"f_mm = {toml_value(self.f_mm)}",
                  f"kappa1_per_mm2 = {toml_value(self.kappa1_per_mm2)}",
                  f"kappa2_per_mm4 = {toml_value(self.kappa2_per_mm4)}",
                  f"Cx_px = {toml_value(self.Cx_px)}",
                  f"Cy_px = {toml_value(self.Cy_px)}",
                  f"sx = {toml_value(self.sx)}",
                  f"T_mm = {toml_value(list(self.T_mm))}",
                  "R = [" + ", ".join(toml_value(list(row)) for row in self.R) + "]"]
        if self.diagnostics is not None:
            d = self.diagnostics
            lines += ["", "[diagnostics]",
                      f"method = \"{d.method}\"",
                      f"parameter_names = {toml_value(list(d.parameter_names))}",
                      "covariance = [" + ", ".join(toml_value(list(row))
                                                   for row in d.covariance) + "]",
                      f"corr_f_Tz = {toml_value(d.corr_f_Tz)}",
                      f"condition_number = {toml_value(d.condition_number)}",
                      f"tilt_deg = {toml_value(d.tilt_deg)}",
                      f"degenerate = {'true' if d.degenerate else 'false'}",
                      f"warnings = {toml_value(list(d.warnings))}"]
        return "\n".join(lines) + "\n"

    def save(self, path: str | Path) -> None:
        """Write :meth:`to_toml` atomically (temporary file, then rename)."""
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(self.to_toml())
        tmp.replace(path)

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        """Read a file written by :meth:`save`."""
        path = Path(path)
        data = load_toml(path, "calibration file")
        try:
            root = Table(data, "")
            camera = CameraConstants.from_mapping(root.raw("camera"), source="camera")
            cal = read_table(CalibrationKeys, root.table("calibration"))
            given = root.has("diagnostics")
            table = root.table("diagnostics")  # known either way, for the unknown-key message
            diagnostics = read_diagnostics(table) if given else None
            root.finish()
        except ConfigError as err:
            raise ConfigError(f"{path}: {err}") from None
        R, T = np.array(cal.R), np.array(cal.T_mm)
        return cls(camera, R, T, cal.f_mm, cal.kappa1_per_mm2, cal.kappa2_per_mm4, cal.Cx_px,
                   cal.Cy_px, cal.sx, diagnostics)
