"""Fallback model for a target nearly parallel to the image: floor-to-image homography + kappa1.

When the target plane is within ~15 deg of fronto-parallel, Tsai's f and Tz are not
separately observable (only Tz / f is), and an unconstrained fit drives f to infinity.
The map from the floor plane to the image is still well determined: an 8-parameter
homography ``H`` from floor ``(x, y, 1)`` [mm] to undistorted sensor ``(Xu, Yu, 1)`` [mm]
plus the radial distortion kappa1 about the nominal image centre. It localises points on
the floor (height 0); a marker above the floor needs f, so it is refused with the reason.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from wmr_opt.config import toml_value
from wmr_opt.errors import CalibrationError
from wmr_opt.vision import nlp
from wmr_opt.vision.model import Diagnostics, ErrorStats, robust_weights
from wmr_opt.vision.sensor import (
    CameraConstants,
    distort,
    pixel_to_sensor,
    sensor_to_pixel,
    undistort,
)

logger = logging.getLogger(__name__)

#: Parameter names of the homography model, in the order of the covariance.
HOMOGRAPHY_PARAMETER_NAMES = ("h11", "h12", "h13", "h21", "h22", "h23", "h31", "h32",
                              "kappa1_per_mm2")


@dataclass(frozen=True)
class HomographyCalibration:
    """Floor-plane calibration: homography floor -> undistorted sensor, plus kappa1.

    Parameters
    ----------
    camera : CameraConstants
    H : ndarray, shape (3, 3)
        ``H[2, 2] = 1``; maps floor ``(x, y, 1)`` [mm] to undistorted sensor [mm].
    kappa1_per_mm2 : float
    Cx_px, Cy_px, sx : float
        Image centre [px] and scale factor (held at the nominal values).
    diagnostics : Diagnostics or None
    """

    camera: CameraConstants
    H: np.ndarray
    kappa1_per_mm2: float
    Cx_px: float
    Cy_px: float
    sx: float = 1.0
    diagnostics: Diagnostics | None = field(default=None, compare=False)

    @property
    def parameter_vector(self) -> np.ndarray:
        """The 9 parameters in the order of :data:`HOMOGRAPHY_PARAMETER_NAMES`."""
        return np.concatenate([self.H.ravel()[:8], [self.kappa1_per_mm2]])

    @classmethod
    def from_parameter_vector(cls, camera: CameraConstants, x: np.ndarray, Cx_px: float,
                              Cy_px: float, sx: float = 1.0,
                              diagnostics: Diagnostics | None = None
                              ) -> HomographyCalibration:
        """Inverse of :attr:`parameter_vector`."""
        H = np.append(np.asarray(x[:8], dtype=float), 1.0).reshape(3, 3)
        return cls(camera, H, float(x[8]), Cx_px, Cy_px, sx, diagnostics)

    def floor_to_pixel(self, floor_mm: np.ndarray) -> np.ndarray:
        """Distorted pixels [px] of floor points ``(x, y)`` [mm], shape (N, 2)."""
        floor_mm = np.asarray(floor_mm, dtype=float)
        hom = np.column_stack([floor_mm[:, :2], np.ones(floor_mm.shape[0])]) @ self.H.T
        sensor_u = hom[:, :2] / hom[:, 2:3]
        sensor_d = distort(sensor_u, self.kappa1_per_mm2)
        return sensor_to_pixel(sensor_d, self.camera, self.Cx_px, self.Cy_px, self.sx)

    def world_to_pixel(self, world_mm: np.ndarray) -> np.ndarray:
        """As :meth:`floor_to_pixel` for points (N, 3) with ``zw = 0``."""
        world_mm = np.asarray(world_mm, dtype=float)
        if world_mm.shape[1] == 3 and np.any(np.abs(world_mm[:, 2]) > 1e-9):
            raise CalibrationError("the homography model maps the floor plane only "
                                   "(zw = 0); a point above the floor needs f")
        return self.floor_to_pixel(world_mm[:, :2])

    def pixel_to_floor(self, pixels_px: np.ndarray) -> np.ndarray:
        """Floor coordinates [mm] of pixels [px], shape (N, 2)."""
        sensor_d = pixel_to_sensor(pixels_px, self.camera, self.Cx_px, self.Cy_px, self.sx)
        sensor_u = undistort(sensor_d, self.kappa1_per_mm2)
        hom = np.column_stack([sensor_u, np.ones(sensor_u.shape[0])]) @ np.linalg.inv(
            self.H).T
        return hom[:, :2] / hom[:, 2:3]

    def distorted_errors_px(self, world_mm: np.ndarray, pixels_px: np.ndarray) -> np.ndarray:
        """Per-point Euclidean error of the predicted distorted pixels [px]."""
        return np.hypot(*(self.world_to_pixel(world_mm) - pixels_px).T)

    def error_stats(self, world_mm: np.ndarray, pixels_px: np.ndarray
                    ) -> tuple[ErrorStats, ErrorStats]:
        """``(distorted, undistorted)`` image-plane error statistics [px]."""
        distorted = ErrorStats.from_errors(self.distorted_errors_px(world_mm, pixels_px))
        hom = np.column_stack([world_mm[:, :2], np.ones(len(world_mm))]) @ self.H.T
        predicted = sensor_to_pixel(hom[:, :2] / hom[:, 2:3], self.camera, self.Cx_px,
                                    self.Cy_px, self.sx)
        sensor_d = pixel_to_sensor(pixels_px, self.camera, self.Cx_px, self.Cy_px, self.sx)
        measured = sensor_to_pixel(undistort(sensor_d, self.kappa1_per_mm2), self.camera,
                                   self.Cx_px, self.Cy_px, self.sx)
        return distorted, ErrorStats.from_errors(np.hypot(*(predicted - measured).T))

    def to_toml(self) -> str:
        """The calibration as TOML text."""
        lines = ["# wmr_opt floor calibration (homography + kappa1 fallback)", "", "[camera]"]
        for key, value in self.camera.as_dict().items():
            lines.append(f"{key} = {toml_value(value)}")
        lines += ["", "[homography]",
                  "H = [" + ", ".join(toml_value(list(row)) for row in self.H) + "]",
                  f"kappa1_per_mm2 = {toml_value(self.kappa1_per_mm2)}",
                  f"Cx_px = {toml_value(self.Cx_px)}",
                  f"Cy_px = {toml_value(self.Cy_px)}",
                  f"sx = {toml_value(self.sx)}"]
        if self.diagnostics is not None:
            d = self.diagnostics
            lines += ["", "[diagnostics]", f"method = \"{d.method}\"",
                      f"parameter_names = {toml_value(list(d.parameter_names))}",
                      "covariance = [" + ", ".join(toml_value(list(row))
                                                   for row in d.covariance) + "]",
                      f"condition_number = {toml_value(d.condition_number)}",
                      f"tilt_deg = {toml_value(d.tilt_deg)}",
                      f"warnings = {toml_value(list(d.warnings))}"]
        return "\n".join(lines) + "\n"

    def save(self, path: str) -> None:
        """Write :meth:`to_toml` atomically."""
        from pathlib import Path

        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(self.to_toml())
        tmp.replace(path)


def homography_dlt(floor_mm: np.ndarray, sensor_mm: np.ndarray) -> np.ndarray:
    """Normalised DLT estimate of ``H`` (floor -> sensor), ``H[2, 2] = 1``."""

    def normaliser(points: np.ndarray) -> np.ndarray:
        centre = points.mean(axis=0)
        scale = math.sqrt(2.0) / max(float(np.mean(np.linalg.norm(points - centre, axis=1))),
                                     1e-300)
        return np.array([[scale, 0, -scale * centre[0]], [0, scale, -scale * centre[1]],
                         [0, 0, 1]])

    A_n, B_n = normaliser(floor_mm), normaliser(sensor_mm)
    a = np.column_stack([floor_mm, np.ones(len(floor_mm))]) @ A_n.T
    b = np.column_stack([sensor_mm, np.ones(len(sensor_mm))]) @ B_n.T
    rows = []
    for (x, y, _), (u, v, _) in zip(a, b, strict=True):
        rows.append([-x, -y, -1, 0, 0, 0, u * x, u * y, u])
        rows.append([0, 0, 0, -x, -y, -1, v * x, v * y, v])
    _, _, vt = np.linalg.svd(np.asarray(rows))
    Hn = vt[-1].reshape(3, 3)
    H = np.linalg.inv(B_n) @ Hn @ A_n
    return H / H[2, 2]


def calibrate_homography(world_mm: np.ndarray, pixels_px: np.ndarray, camera: CameraConstants,
                         robust: str = "none", reason: str = "",
                         tilt_deg: float = math.nan) -> HomographyCalibration:
    """Fit the floor-to-image homography plus kappa1 (CasADi/IPOPT) to coplanar points.

    Parameters
    ----------
    world_mm : ndarray, shape (N, 3)
        Points on the floor ``zw = const`` [mm] (checked by the caller).
    pixels_px : ndarray, shape (N, 2)
        Observed pixels [px].
    camera : CameraConstants
        Sensor constants (the nominal centre is the distortion centre).
    robust : {"none", "huber", "3sigma"}
        Robust re-weighting, as :func:`wmr_opt.vision.tsai.calibrate`.
    reason : str
        Why the fallback was used (becomes the first warning).
    tilt_deg : float
        Target tilt estimated by Stage 1 [deg] (reported in the diagnostics).

    Returns
    -------
    HomographyCalibration
    """
    floor = np.asarray(world_mm, dtype=float)[:, :2]
    pixels = np.asarray(pixels_px, dtype=float)
    n = floor.shape[0]
    sx = camera.sx
    sensor = pixel_to_sensor(pixels, camera, camera.Cx_px, camera.Cy_px, sx)
    H0 = homography_dlt(floor, sensor)
    x0 = np.concatenate([H0.ravel()[:8], [0.0]])
    r2max = max(float(np.max(np.sum(sensor ** 2, axis=1))), 1e-12)
    scale = np.concatenate([np.maximum(np.abs(x0[:8]), 1e-6 * np.max(np.abs(x0[:8]))),
                            [1.0 / r2max]])
    consts = [camera.dpx_mm, camera.dy_mm, sx, camera.Cx_px, camera.Cy_px]
    weights = np.ones(n)
    solver = nlp.homography_solver(n)
    x = x0
    for _ in range(12):
        p = np.concatenate([floor.T.ravel(), pixels.T.ravel(), weights, x0, scale, consts])
        sol = solver(x0=np.zeros(9), p=p)
        nlp.check_status(solver, "homography")
        x = x0 + scale * np.asarray(sol["x"]).ravel()
        if robust == "none":
            break
        model = HomographyCalibration.from_parameter_vector(camera, x, camera.Cx_px,
                                                            camera.Cy_px, sx)
        new_weights = robust_weights(model.distorted_errors_px(world_mm, pixels), robust)
        if np.allclose(new_weights, weights, atol=1e-6, rtol=0):
            break
        weights = new_weights
    r, J = nlp.homography_jacobian(n)(x, floor, pixels, consts)
    r, J = np.asarray(r).ravel(), np.asarray(J)
    w2 = np.concatenate([weights, weights])
    dof = max(2 * int(np.count_nonzero(weights > 0)) - 9, 1)
    s2 = float(np.sum(w2 * r * r)) / dof
    JtJ = J.T @ (J * w2[:, None])
    norms = np.sqrt(np.maximum(np.diag(JtJ), 1e-300))
    scaled = JtJ / np.outer(norms, norms)
    cov = s2 * np.linalg.inv(scaled) / np.outer(norms, norms)
    warnings = (reason,) if reason else ()
    diagnostics = Diagnostics(HOMOGRAPHY_PARAMETER_NAMES, cov, math.nan,
                              float(np.linalg.cond(scaled)), tilt_deg, True, warnings,
                              weights > 0, "homography")
    return HomographyCalibration.from_parameter_vector(camera, x, camera.Cx_px, camera.Cy_px,
                                                       sx, diagnostics)

