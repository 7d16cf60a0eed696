"""Tsai's sensor model: camera constants, pixel <-> sensor millimetres, radial distortion.

Conventions follow Tsai (1987) and Willson's reference implementation (v3.0b3):

* frame buffer pixel ``(Xf, Yf)`` (X along columns, Y along rows) to distorted sensor
  coordinates ``Xd = dpx (Xf - Cx) / sx``, ``Yd = dy (Yf - Cy)`` [mm], with
  ``dpx = dx Ncx / Nfx`` (paper eq. 24);
* radial distortion ``Xu = Xd (1 + kappa1 r^2 + kappa2 r^4)``, ``r^2 = Xd^2 + Yd^2``;
* rotation ``R = Rz(Rz) Ry(Ry) Rx(Rx)``, camera = R world + T.

Millimetres and pixels are the units of this sub-package (they are the units of the
calibration data and of the floor), so they appear in the names.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from wmr_opt.config import REQUIRED, Table, check_fields, key, load_toml, read_table
from wmr_opt.errors import ConfigError

logger = logging.getLogger(__name__)

#: Newton iterations used to invert the radial distortion (quadratic convergence; the
#: distortion of real lenses is a few per cent at the image corner).
DISTORTION_NEWTON_STEPS = 8


@dataclass(frozen=True)
class CameraConstants:
    """Constants of the camera and frame grabber (known before calibration).

    Parameters
    ----------
    Ncx : float
        Number of sensor elements in the X (column) direction.
    Nfx : float
        Number of pixels per line in the frame buffer.
    dx_mm, dy_mm : float
        Centre-to-centre distance of adjacent sensor elements in X and Y [mm].
    Cx_px, Cy_px : float
        Nominal image centre [px].
    sx : float
        Horizontal scale factor (uncertainty of the frame-grabber timing), 1 for digital
        cameras.
    f_mm : float or None
        Focal length to hold fixed [mm], or None to estimate it.
    width_px, height_px : int or None
        Image size [px] (for maps and figures); None if unknown.
    """

    Ncx: float = key(REQUIRED, "number", minimum=0.0, exclusive=True,
                     help="sensor elements in the X (column) direction")
    Nfx: float = key(REQUIRED, "number", minimum=0.0, exclusive=True,
                     help="pixels per line in the frame buffer")
    dx_mm: float = key(REQUIRED, "number", unit="mm", minimum=0.0, exclusive=True,
                       help="centre-to-centre distance of sensor elements in X")
    dy_mm: float = key(REQUIRED, "number", unit="mm", minimum=0.0, exclusive=True,
                       help="centre-to-centre distance of sensor elements in Y")
    Cx_px: float = key(REQUIRED, "number", unit="px", help="nominal image centre, X")
    Cy_px: float = key(REQUIRED, "number", unit="px", help="nominal image centre, Y")
    sx: float = key(1.0, "number", minimum=0.0, exclusive=True,
                    help="horizontal scale factor (1 for digital cameras)")
    f_mm: float | None = key(None, "number", unit="mm", minimum=0.0, exclusive=True,
                             optional=True, help="focal length to hold fixed (absent: "
                                                 "estimated)")
    width_px: int | None = key(None, "integer", unit="px", minimum=1, optional=True,
                               help="image width (for maps and figures)")
    height_px: int | None = key(None, "integer", unit="px", minimum=1, optional=True,
                                help="image height (for maps and figures)")

    def __post_init__(self) -> None:
        for name in ("width_px", "height_px"):  # NumPy integers built in Python
            value = getattr(self, name)
            if isinstance(value, np.integer):
                object.__setattr__(self, name, int(value))
        check_fields(self, "camera")

    @property
    def dpx_mm(self) -> float:
        """Effective X element spacing in the frame buffer, ``dx Ncx / Nfx`` [mm]."""
        return self.dx_mm * self.Ncx / self.Nfx

    @classmethod
    def from_mapping(cls, data: dict, source: str = "camera") -> CameraConstants:
        """Build from a mapping (e.g. parsed TOML); unknown or missing keys are an error.

        Parameters
        ----------
        data : dict
            Keys as the field names of this class.
        source : str
            Dotted path of the table, in error messages (``"<source>.<key>: expected
            ..."``; ``""`` for a file whose keys are at the top).
        """
        return read_table(cls, Table(data, source))

    @classmethod
    def from_toml(cls, path: str | Path) -> CameraConstants:
        """Read a ``CAMERA.toml`` file (keys as :meth:`from_mapping`).

        The keys are at the top or in a ``[camera]`` table; errors read ``"<file>: <key>:
        expected ..., got ..."``.
        """
        path = Path(path)
        data = load_toml(path, "camera file")
        source = ""
        if "camera" in data and isinstance(data["camera"], dict) and len(data) == 1:
            data, source = data["camera"], "camera"
        try:
            return cls.from_mapping(data, source=source)
        except ConfigError as err:
            raise ConfigError(f"{path}: {err}") from None

    def as_dict(self) -> dict:
        """The constants as a plain dict (None values left out)."""
        return {f.name: getattr(self, f.name) for f in fields(self)
                if getattr(self, f.name) is not None}


def pixel_to_sensor(pixels_px: np.ndarray, camera: CameraConstants,
                    Cx_px: float, Cy_px: float, sx: float) -> np.ndarray:
    """Frame-buffer pixels to distorted sensor coordinates (paper eq. 24).

    Parameters
    ----------
    pixels_px : ndarray, shape (N, 2)
        ``(Xf, Yf)`` [px].
    camera : CameraConstants
        Sensor constants.
    Cx_px, Cy_px : float
        Image centre [px].
    sx : float
        Horizontal scale factor.

    Returns
    -------
    ndarray, shape (N, 2)
        ``(Xd, Yd)`` [mm].
    """
    pixels_px = np.asarray(pixels_px, dtype=float)
    out = np.empty_like(pixels_px)
    out[..., 0] = camera.dpx_mm * (pixels_px[..., 0] - Cx_px) / sx
    out[..., 1] = camera.dy_mm * (pixels_px[..., 1] - Cy_px)
    return out


def sensor_to_pixel(sensor_mm: np.ndarray, camera: CameraConstants,
                    Cx_px: float, Cy_px: float, sx: float) -> np.ndarray:
    """Distorted sensor coordinates [mm] to frame-buffer pixels [px] (inverse of eq. 24)."""
    sensor_mm = np.asarray(sensor_mm, dtype=float)
    out = np.empty_like(sensor_mm)
    out[..., 0] = sx * sensor_mm[..., 0] / camera.dpx_mm + Cx_px
    out[..., 1] = sensor_mm[..., 1] / camera.dy_mm + Cy_px
    return out


def undistort(sensor_d_mm: np.ndarray, kappa1_per_mm2: float,
              kappa2_per_mm4: float = 0.0) -> np.ndarray:
    """Distorted to undistorted sensor coordinates, ``Xu = Xd (1 + k1 r^2 + k2 r^4)`` [mm]."""
    sensor_d_mm = np.asarray(sensor_d_mm, dtype=float)
    r2 = np.sum(sensor_d_mm * sensor_d_mm, axis=-1, keepdims=True)
    return sensor_d_mm * (1.0 + kappa1_per_mm2 * r2 + kappa2_per_mm4 * r2 * r2)


def distort(sensor_u_mm: np.ndarray, kappa1_per_mm2: float,
            kappa2_per_mm4: float = 0.0) -> np.ndarray:
    """Undistorted to distorted sensor coordinates (inverse of :func:`undistort`) [mm].

    Solves ``s (1 + k1 ru^2 s^2 + k2 ru^4 s^4) = 1`` for the radial ratio ``s = rd / ru``
    by Newton's method from ``s = 1`` (no division by ``ru``, exact at the centre).
    Points beyond the radius where the distortion folds over come back NaN.
    """
    sensor_u_mm = np.asarray(sensor_u_mm, dtype=float)
    return sensor_u_mm * distortion_ratio(sensor_u_mm, kappa1_per_mm2, kappa2_per_mm4)


def distortion_ratio(sensor_u_mm: np.ndarray, kappa1_per_mm2: float,
                     kappa2_per_mm4: float = 0.0) -> np.ndarray:
    """The ratio ``s = rd / ru`` of :func:`distort`, shape (..., 1) (NaN beyond the fold)."""
    ru2 = np.sum(sensor_u_mm * sensor_u_mm, axis=-1, keepdims=True)
    a = kappa1_per_mm2 * ru2
    b = kappa2_per_mm4 * ru2 * ru2
    s = np.ones_like(ru2)
    for _ in range(DISTORTION_NEWTON_STEPS):
        s2 = s * s
        h = s * (1.0 + a * s2 + b * s2 * s2) - 1.0
        dh = 1.0 + 3.0 * a * s2 + 5.0 * b * s2 * s2
        s = s - h / dh
        if not np.any(np.abs(h) > 1e-15):  # NaN-safe: NaN never compares greater
            break
    s2 = s * s
    bad = (np.abs(s * (1.0 + a * s2 + b * s2 * s2) - 1.0) > 1e-9) | (
        1.0 + 3.0 * a * s2 + 5.0 * b * s2 * s2 <= 0)
    return np.where(bad, np.nan, s)


def rotation_from_rpy(Rx_rad: float, Ry_rad: float, Rz_rad: float) -> np.ndarray:
    """``R = Rz(Rz) Ry(Ry) Rx(Rx)`` (Willson's convention, see the data README)."""
    sa, ca = math.sin(Rx_rad), math.cos(Rx_rad)
    sb, cb = math.sin(Ry_rad), math.cos(Ry_rad)
    sg, cg = math.sin(Rz_rad), math.cos(Rz_rad)
    return np.array([
        [cb * cg, cg * sa * sb - ca * sg, sa * sg + ca * cg * sb],
        [cb * sg, sa * sb * sg + ca * cg, ca * sb * sg - cg * sa],
        [-sb, cb * sa, ca * cb],
    ])


def rpy_from_rotation(R: np.ndarray) -> tuple[float, float, float]:
    """Angles ``(Rx, Ry, Rz)`` [rad] of ``R`` (Willson's ``solve_RPY_transform``)."""
    R = np.asarray(R, dtype=float)
    rz = math.atan2(R[1, 0], R[0, 0])
    sg, cg = math.sin(rz), math.cos(rz)
    ry = math.atan2(-R[2, 0], R[0, 0] * cg + R[1, 0] * sg)
    rx = math.atan2(R[0, 2] * sg - R[1, 2] * cg, R[1, 1] * cg - R[0, 1] * sg)
    return rx, ry, rz


def orthonormalise(R: np.ndarray) -> np.ndarray:
    """Nearest rotation matrix to ``R`` (Frobenius norm, via the SVD)."""
    u, _, vt = np.linalg.svd(np.asarray(R, dtype=float))
    Q = u @ vt
    if np.linalg.det(Q) < 0:
        u[:, -1] = -u[:, -1]
        Q = u @ vt
    return Q
