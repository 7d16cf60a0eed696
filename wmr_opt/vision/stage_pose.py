"""The marker's pose from its corners and the pose's uncertainty from the calibration's.

:func:`pose_from_corners` is the geometry of :func:`wmr_opt.vision.detect.detect_robot_pose`
(the centre where the floor diagonals cross, the heading of the top and bottom edges)
applied to given corner pixels, so that the pose can be differentiated;
:func:`calibration_pose_covariance` propagates a calibration's parameter covariance to the
pose (first order, central differences over the free parameters), which is what the
``vision`` stage compares the localisation errors with.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from wmr_opt.errors import CalibrationError
from wmr_opt.vision.localize import pixel_to_floor
from wmr_opt.vision.model import PARAMETER_NAMES, Calibration

logger = logging.getLogger(__name__)


def pose_from_corners(calibration: Calibration, corners_px: np.ndarray,
                      height_mm: float = 0.0) -> np.ndarray:
    """The marker's pose from its four corner pixels, as ``detect_robot_pose`` computes it.

    Parameters
    ----------
    calibration : Calibration
        The camera.
    corners_px : ndarray, shape (4, 2)
        Corners in ArUco's order [px].
    height_mm : float
        Height of the marker above the floor [mm].

    Returns
    -------
    ndarray, shape (3,)
        ``(x_mm, y_mm, heading_rad)``.
    """
    p0, p1, p2, p3 = pixel_to_floor(calibration, np.asarray(corners_px, float), height_mm)
    d1, d2 = p2 - p0, p3 - p1
    denom = d1[0] * d2[1] - d1[1] * d2[0]
    t = ((p1[0] - p0[0]) * d2[1] - (p1[1] - p0[1]) * d2[0]) / denom
    centre = p0 + t * d1
    edge = (p1 - p0) + (p2 - p3)
    return np.array([centre[0], centre[1], math.atan2(edge[1], edge[0])])


def wrap_angle_rad(angle_rad: float | np.ndarray) -> float | np.ndarray:
    """``angle_rad`` wrapped into (-pi, pi] [rad]."""
    return np.pi - np.mod(np.pi - np.asarray(angle_rad, dtype=float), 2 * np.pi)


def calibration_pose_covariance(calibration: Calibration, corners_px: np.ndarray,
                                height_mm: float = 0.0) -> np.ndarray:
    """Covariance of :func:`pose_from_corners` caused by the calibration's uncertainty.

    Parameters
    ----------
    calibration : Calibration
        With diagnostics (the covariance of its free parameters).
    corners_px : ndarray, shape (4, 2)
        The marker's corners [px] (held fixed: detection noise is not included).
    height_mm : float
        Height of the marker above the floor [mm].

    Returns
    -------
    ndarray, shape (3, 3)
        Over ``(x_mm, y_mm, heading_rad)`` [mm^2, mm rad, rad^2].

    Raises
    ------
    CalibrationError
        The calibration carries no covariance.
    """
    diagnostics = calibration.diagnostics
    if diagnostics is None:
        raise CalibrationError("this calibration carries no covariance (diagnostics)")
    x = calibration.parameter_vector
    cov = diagnostics.covariance
    J = np.empty((3, len(diagnostics.parameter_names)))
    for k, name in enumerate(diagnostics.parameter_names):
        i = PARAMETER_NAMES.index(name)
        h = max(math.sqrt(max(cov[k, k], 0.0)) * 1e-2, 1e-12 * max(abs(x[i]), 1.0))
        xp, xm = x.copy(), x.copy()
        xp[i] += h
        xm[i] -= h
        plus = pose_from_corners(Calibration.from_parameter_vector(
            calibration.camera, xp, calibration.sx), corners_px, height_mm)
        minus = pose_from_corners(Calibration.from_parameter_vector(
            calibration.camera, xm, calibration.sx), corners_px, height_mm)
        diff = plus - minus
        diff[2] = wrap_angle_rad(diff[2])
        J[:, k] = diff / (2 * h)
    return J @ cov @ J.T
