"""Pixel <-> floor through a calibrated camera, with the predicted position uncertainty.

The floor is the calibration target's plane ``zw = 0``; a marker at height ``h`` above it
(towards the camera) lies in the plane ``zw = +h`` if the camera is on the side ``zw > 0``
(a right-handed floor frame seen from above) and ``zw = -h`` otherwise (as in Willson's
data). All functions are vectorised over points (batch first).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wmr_opt.config import REQUIRED, Table, key, load_toml, read_table
from wmr_opt.errors import CalibrationError, ConfigError
from wmr_opt.vision.homography import HomographyCalibration
from wmr_opt.vision.model import PARAMETER_NAMES, Calibration, Diagnostics, read_diagnostics
from wmr_opt.vision.sensor import CameraConstants

logger = logging.getLogger(__name__)

AnyCalibration = Calibration | HomographyCalibration


def _check_height(calibration: AnyCalibration, height_mm: float) -> None:
    if isinstance(calibration, HomographyCalibration) and height_mm != 0.0:
        raise CalibrationError(
            f"marker height {height_mm:g} mm needs f and Tz, but this calibration is the "
            "floor homography (the target was nearly parallel to the image); recalibrate "
            "with a tilted target or give camera f_mm")


def plane_z_mm(calibration: Calibration, height_mm: float) -> float:
    """World ``zw`` [mm] of the plane ``height_mm`` above the floor, on the camera's side."""
    return float(height_mm) * (1.0 if calibration.camera_centre_mm[2] >= 0 else -1.0)


def pixel_to_floor(calibration: AnyCalibration, pixels_px: np.ndarray,
                   height_mm: float = 0.0) -> np.ndarray:
    """Floor coordinates of image points.

    Parameters
    ----------
    calibration : Calibration or HomographyCalibration
        The calibrated camera.
    pixels_px : ndarray, shape (N, 2)
        Observed (distorted) pixels ``(Xf, Yf)`` [px].
    height_mm : float
        Height of the observed point above the floor, towards the camera [mm].

    Returns
    -------
    ndarray, shape (N, 2)
        ``(xw, yw)`` [mm] where the viewing ray meets the plane ``height_mm`` above the
        floor (see :func:`plane_z_mm`).
    """
    pixels_px = np.asarray(pixels_px, dtype=float).reshape(-1, 2)
    _check_height(calibration, height_mm)
    if isinstance(calibration, HomographyCalibration):
        return calibration.pixel_to_floor(pixels_px)
    sensor_u = calibration.pixel_to_undistorted_sensor(pixels_px)
    R = calibration.R
    centre = calibration.camera_centre_mm
    # ray direction in world coordinates: R^T (Xu, Yu, f)
    dx = R[0, 0] * sensor_u[:, 0] + R[1, 0] * sensor_u[:, 1] + R[2, 0] * calibration.f_mm
    dy = R[0, 1] * sensor_u[:, 0] + R[1, 1] * sensor_u[:, 1] + R[2, 1] * calibration.f_mm
    dz = R[0, 2] * sensor_u[:, 0] + R[1, 2] * sensor_u[:, 1] + R[2, 2] * calibration.f_mm
    s = (plane_z_mm(calibration, height_mm) - centre[2]) / dz
    out = np.empty_like(sensor_u)
    out[:, 0] = centre[0] + s * dx
    out[:, 1] = centre[1] + s * dy
    return out


def floor_to_pixel(calibration: AnyCalibration, floor_mm: np.ndarray,
                   height_mm: float = 0.0) -> np.ndarray:
    """Image pixels [px] of floor points ``(xw, yw)`` [mm] at ``height_mm`` (N, 2)."""
    floor_mm = np.asarray(floor_mm, dtype=float).reshape(-1, 2)
    _check_height(calibration, height_mm)
    if isinstance(calibration, HomographyCalibration):
        return calibration.floor_to_pixel(floor_mm)
    world = np.column_stack([floor_mm, np.full(floor_mm.shape[0],
                                               plane_z_mm(calibration, height_mm))])
    return calibration.world_to_pixel(world)


def _with_parameters(calibration: AnyCalibration, x: np.ndarray) -> AnyCalibration:
    if isinstance(calibration, HomographyCalibration):
        return HomographyCalibration.from_parameter_vector(
            calibration.camera, x, calibration.Cx_px, calibration.Cy_px, calibration.sx)
    return Calibration.from_parameter_vector(calibration.camera, x, calibration.sx)


def _diagnostics(calibration: AnyCalibration) -> Diagnostics:
    if calibration.diagnostics is None:
        raise CalibrationError("this calibration carries no covariance (diagnostics); "
                               "recalibrate to get position uncertainties")
    return calibration.diagnostics


def _parameter_jacobian(calibration: AnyCalibration, pixels_px: np.ndarray,
                        height_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Jacobian of :func:`pixel_to_floor` over the free parameters, and their covariance.

    Central differences, step 1 % of each parameter's standard deviation.

    Returns
    -------
    (J, cov) : ndarray, shapes (N, 2, p) [mm per unit] and (p, p)
    """
    diagnostics = _diagnostics(calibration)
    x = calibration.parameter_vector
    names = (PARAMETER_NAMES if isinstance(calibration, Calibration)
             else diagnostics.parameter_names)
    index = [names.index(name) for name in diagnostics.parameter_names]
    cov = diagnostics.covariance
    n = pixels_px.shape[0]
    J = np.empty((n, 2, len(index)))
    for k, i in enumerate(index):
        h = max(np.sqrt(max(cov[k, k], 0.0)) * 1e-2, 1e-12 * max(abs(x[i]), 1.0))
        xp, xm = x.copy(), x.copy()
        xp[i] += h
        xm[i] -= h
        J[:, :, k] = (pixel_to_floor(_with_parameters(calibration, xp), pixels_px, height_mm)
                      - pixel_to_floor(_with_parameters(calibration, xm), pixels_px,
                                       height_mm)) / (2 * h)
    return J, cov


def position_covariance_mm2(calibration: AnyCalibration, pixels_px: np.ndarray,
                            height_mm: float = 0.0, pixel_std_px: float = 0.0) -> np.ndarray:
    """Predicted covariance of :func:`pixel_to_floor` [mm^2].

    Propagates the calibration's parameter covariance (first order, central differences
    over the free parameters) and, if ``pixel_std_px > 0``, an isotropic detection noise of
    that standard deviation in each pixel coordinate.

    Returns
    -------
    ndarray, shape (N, 2, 2)
    """
    pixels_px = np.asarray(pixels_px, dtype=float).reshape(-1, 2)
    n = pixels_px.shape[0]
    J, cov = _parameter_jacobian(calibration, pixels_px, height_mm)
    out = np.einsum("nik,kl,njl->nij", J, cov, J)
    if pixel_std_px > 0:
        h = 1e-3
        Jp = np.empty((n, 2, 2))
        for axis in range(2):
            dp = np.zeros(2)
            dp[axis] = h
            Jp[:, :, axis] = (pixel_to_floor(calibration, pixels_px + dp, height_mm)
                              - pixel_to_floor(calibration, pixels_px - dp, height_mm)) / (2 * h)
        out += pixel_std_px ** 2 * np.einsum("nik,njk->nij", Jp, Jp)
    return out


def rms_error_modes_mm2(calibration: AnyCalibration, pixels_px: np.ndarray,
                        height_mm: float = 0.0) -> np.ndarray:
    """Variances of the independent modes of the calibration-induced RMS floor error.

    To first order, a calibration error ``dp ~ N(0, cov)`` moves the floor points of
    ``pixels_px`` by ``J dp``; the mean squared displacement over the points is the
    quadratic form ``dp^T M dp``, ``M = mean_n J_n^T J_n``, which is a weighted sum of
    independent chi-square(1) variables with the weights returned here (the eigenvalues of
    ``C^1/2 M C^1/2``, ``C`` the calibration covariance). Their sum is the expected mean
    squared error; how unequal they are decides the shape of its distribution (one
    dominant mode: a long tail; ``k`` equal modes: a chi distribution with ``k`` degrees of
    freedom).

    Parameters
    ----------
    calibration : Calibration or HomographyCalibration
        With diagnostics (covariance).
    pixels_px : ndarray, shape (N, 2)
        Pixels whose floor points make up the RMS [px].
    height_mm : float
        Marker height above the floor [mm].

    Returns
    -------
    ndarray, shape (p,)
        Mode variances [mm^2], largest first.
    """
    pixels_px = np.asarray(pixels_px, dtype=float).reshape(-1, 2)
    J, cov = _parameter_jacobian(calibration, pixels_px, height_mm)
    M = np.einsum("nik,nil->kl", J, J) / pixels_px.shape[0]
    w, V = np.linalg.eigh(cov)
    root = V @ np.diag(np.sqrt(np.maximum(w, 0.0))) @ V.T
    return np.sort(np.maximum(np.linalg.eigvalsh(root @ M @ root), 0.0))[::-1]


def rms_error_quantiles_mm(calibration: AnyCalibration, pixels_px: np.ndarray,
                           percentiles: tuple[float, ...] = (50.0, 95.0),
                           height_mm: float = 0.0, samples: int = 200_000,
                           seed: int = 0) -> np.ndarray:
    """Predicted percentiles of the calibration-induced RMS floor error [mm].

    The distribution of the RMS over ``pixels_px`` of the floor displacement that the
    calibration's own uncertainty causes (noise-free pixels; first order, Gaussian
    parameter errors with the calibration covariance), by Monte Carlo over the modes of
    :func:`rms_error_modes_mm2`. For a maximum-likelihood calibration this is what repeated
    calibrations scatter like; a p95 / median above it would mean trials that went astray.

    Parameters
    ----------
    calibration : Calibration or HomographyCalibration
        With diagnostics (covariance).
    pixels_px : ndarray, shape (N, 2)
        Pixels whose floor points make up the RMS [px].
    percentiles : tuple of float
        Which percentiles (0-100).
    height_mm : float
        Marker height above the floor [mm].
    samples : int
        Monte Carlo draws.
    seed : int
        Seed of the draws.

    Returns
    -------
    ndarray, shape (len(percentiles),)
        [mm]
    """
    modes = rms_error_modes_mm2(calibration, pixels_px, height_mm)
    z = np.random.default_rng(seed).standard_normal((samples, modes.size))
    return np.percentile(np.sqrt((z * z) @ modes), percentiles)


def position_std_mm(calibration: AnyCalibration, pixels_px: np.ndarray,
                    height_mm: float = 0.0, pixel_std_px: float = 0.0) -> np.ndarray:
    """Predicted position standard deviation ``sqrt(trace(cov))`` [mm], shape (N,)."""
    cov = position_covariance_mm2(calibration, pixels_px, height_mm, pixel_std_px)
    return np.sqrt(np.maximum(cov[:, 0, 0] + cov[:, 1, 1], 0.0))


def std_map(calibration: AnyCalibration, x_mm: np.ndarray, y_mm: np.ndarray,
            height_mm: float = 0.0, pixel_std_px: float = 0.0) -> np.ndarray:
    """Predicted position std [mm] over a floor grid ``x_mm`` x ``y_mm``.

    Returns
    -------
    ndarray, shape (len(y_mm), len(x_mm))
    """
    gx, gy = np.meshgrid(np.asarray(x_mm, float), np.asarray(y_mm, float))
    floor = np.column_stack([gx.ravel(), gy.ravel()])
    pixels = floor_to_pixel(calibration, floor, height_mm)
    return position_std_mm(calibration, pixels, height_mm, pixel_std_px).reshape(gx.shape)


@dataclass(frozen=True)
class HomographyKeys:
    """The ``[homography]`` table of a calibration file (the fallback model).

    Attributes
    ----------
    H, kappa1_per_mm2, Cx_px, Cy_px, sx : see their ``help``
        Each field is a :func:`~wmr_opt.config.key`; its type, unit, default and
        meaning are in its declaration and in ``docs/file_keys.md``.
    """

    H: tuple[tuple[float, ...], ...] = key(REQUIRED, "matrix", rows=3, length=3,
                                           help="the homography (scaled to H[2][2] = 1 on reading)")
    kappa1_per_mm2: float = key(REQUIRED, "number", unit="1/mm^2",
                                help="radial distortion coefficient")
    Cx_px: float = key(REQUIRED, "number", unit="px", help="image centre, X")
    Cy_px: float = key(REQUIRED, "number", unit="px", help="image centre, Y")
    sx: float = key(REQUIRED, "number", minimum=0.0, exclusive=True,
                    help="horizontal scale factor")


def load_calibration(path: str | Path) -> AnyCalibration:
    """Read a calibration file written by ``wmr-opt calibrate --out`` (either model)."""
    path = Path(path)
    data = load_toml(path, "calibration file")
    if "homography" not in data:
        return Calibration.load(path)
    try:
        root = Table(data, "")
        camera = CameraConstants.from_mapping(root.raw("camera", {}), source="camera")
        h = read_table(HomographyKeys, root.table("homography"))
        given = root.has("diagnostics")
        table = root.table("diagnostics")  # known either way, for the unknown-key message
        diagnostics = (read_diagnostics(table, method="homography", homography=True)
                       if given else None)
        root.finish()
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from None
    H = np.array(h.H)
    return HomographyCalibration(camera, H / H[2, 2], h.kappa1_per_mm2, h.Cx_px, h.Cy_px,
                                 h.sx, diagnostics)
