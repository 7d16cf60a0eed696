"""Frame-to-frame floor-position noise of the camera, from a calibration and a pixel noise.

A marker detected with isotropic pixel noise ``sigma`` [px] is located on the floor with
covariance ``sigma^2 J J^T`` [mm^2], ``J`` the Jacobian of the pixel-to-floor map at its
pixel: larger far from the camera and towards the image's edge. The simulator draws each
frame's position error from the Cholesky factor of that covariance, interpolated over the
floor (:class:`wmr_opt.sim.measurement.NoiseGrid`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wmr_opt.vision.localize import floor_to_pixel, load_calibration, pixel_to_floor


def pixel_noise_covariance_mm2(calibration: object, floor_mm: np.ndarray,
                               pixel_std_px: float, height_mm: float = 0.0) -> np.ndarray:
    """Floor covariance of a marker seen with ``pixel_std_px`` detection noise [mm^2].

    Parameters
    ----------
    calibration : Calibration or homography calibration
        As :func:`wmr_opt.vision.localize.load_calibration` returns.
    floor_mm : numpy.ndarray
        Floor points, shape ``(N, 2)`` [mm].
    pixel_std_px : float
        Standard deviation of each pixel coordinate [px].
    height_mm : float
        Height of the marker above the floor [mm].

    Returns
    -------
    numpy.ndarray
        Shape ``(N, 2, 2)`` [mm^2].
    """
    floor_mm = np.asarray(floor_mm, dtype=float).reshape(-1, 2)
    pixels = floor_to_pixel(calibration, floor_mm, height_mm)
    h = 1e-3
    jac = np.empty((floor_mm.shape[0], 2, 2))
    for axis in range(2):
        dp = np.zeros(2)
        dp[axis] = h
        jac[:, :, axis] = (pixel_to_floor(calibration, pixels + dp, height_mm)
                           - pixel_to_floor(calibration, pixels - dp, height_mm)) / (2 * h)
    return pixel_std_px ** 2 * np.einsum("nik,njk->nij", jac, jac)


def floor_noise_factors_mm(path: str | Path, x_mm: np.ndarray, y_mm: np.ndarray,
                           pixel_std_px: float) -> np.ndarray:
    """Cholesky factors ``l11, l21, l22`` of the floor noise on a grid [mm].

    Parameters
    ----------
    path : path
        Calibration file (``wmr-opt calibrate --out``).
    x_mm, y_mm : numpy.ndarray
        Grid lines [mm].
    pixel_std_px : float
        Standard deviation of each pixel coordinate [px].

    Returns
    -------
    numpy.ndarray
        Shape ``(len(y_mm), len(x_mm), 3)`` [mm].
    """
    calibration = load_calibration(path)
    gx, gy = np.meshgrid(np.asarray(x_mm, float), np.asarray(y_mm, float))
    cov = pixel_noise_covariance_mm2(calibration, np.column_stack([gx.ravel(), gy.ravel()]),
                                     pixel_std_px)
    l11 = np.sqrt(np.maximum(cov[:, 0, 0], 0.0))
    l21 = np.divide(cov[:, 1, 0], l11, out=np.zeros_like(l11), where=l11 > 0)
    l22 = np.sqrt(np.maximum(cov[:, 1, 1] - l21 ** 2, 0.0))
    return np.stack([l11, l21, l22], axis=1).reshape(gx.shape + (3,))
