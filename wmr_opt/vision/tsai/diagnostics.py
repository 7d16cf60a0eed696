"""Diagnostics of a Tsai calibration: covariance, degeneracy, the homography fallback.

The covariance of the distorted-pixel residuals gives the parameters' standard deviations,
corr(f, Tz) and the condition number; with the target tilt they decide whether f and Tz
are separately observable (a target nearly parallel to the image: they are not, only
Tz / f is). Then the calibration holds f at a given value, or fits the plane-to-image
homography plus kappa1 instead (:mod:`wmr_opt.vision.homography`).
"""

from __future__ import annotations

import logging
import math
from typing import Literal

import numpy as np

from wmr_opt.vision import nlp
from wmr_opt.vision.homography import HomographyCalibration, calibrate_homography
from wmr_opt.vision.model import PARAMETER_NAMES, Calibration, Diagnostics
from wmr_opt.vision.sensor import CameraConstants

logger = logging.getLogger(__name__)

Robust = Literal["none", "huber", "3sigma"]

#: Below this tilt of the target plane [deg], f and Tz are treated as not separable.
DEGENERATE_TILT_DEG = 15.0
#: Above this |corr(f, Tz)| the calibration warns that f and Tz trade off.
DEGENERATE_CORR = 0.999


def tilt_deg(R: np.ndarray) -> float:
    """Tilt of the target plane to the image plane [deg]: the angle between the normals.

    Parameters
    ----------
    R : ndarray, shape (3, 3)
        World-to-camera rotation (the target plane is ``zw = const``).

    Returns
    -------
    float
        ``acos(|r9|)`` in degrees, in [0, 90].
    """
    return math.degrees(math.acos(min(abs(float(R[2, 2])), 1.0)))


def is_degenerate(tilt: float, corr: float) -> bool:
    """Whether f and Tz are not separately observable.

    Parameters
    ----------
    tilt : float
        Target tilt [deg] (:func:`tilt_deg`).
    corr : float
        corr(f, Tz) of the covariance (NaN when either is held fixed).

    Returns
    -------
    bool
        ``tilt`` below :data:`DEGENERATE_TILT_DEG` or ``|corr|`` above
        :data:`DEGENERATE_CORR`.
    """
    return tilt < DEGENERATE_TILT_DEG or (math.isfinite(corr) and abs(corr) > DEGENERATE_CORR)


def weighted_covariance(r: np.ndarray, J: np.ndarray, weights: np.ndarray
                        ) -> tuple[np.ndarray, float]:
    """Covariance ``s^2 (J^T W J)^-1`` of least-squares parameters and its condition number.

    ``s^2 = sum(w e^2) / (2 n - p)``, n the points with a positive weight (2 residuals
    each), p the number of columns of ``J``. The condition number is that of ``J^T W J``
    with its columns scaled to unit norm.

    Parameters
    ----------
    r : ndarray, shape (2N,)
        Residuals, all X then all Y [px].
    J : ndarray, shape (2N, p)
        Their Jacobian over the free parameters [px per unit].
    weights : ndarray, shape (N,)
        Point weights (0: rejected).

    Returns
    -------
    (covariance (p, p), condition_number)
        Covariance in the parameters' units squared; infinite where ``J^T W J`` is singular.
    """
    w2 = np.concatenate([weights, weights])
    n_used = int(np.count_nonzero(weights > 0))
    p = J.shape[1]
    dof = max(2 * n_used - p, 1)
    s2 = float(np.sum(w2 * r * r)) / dof
    JtJ = J.T @ (J * w2[:, None])
    norms = np.sqrt(np.maximum(np.diag(JtJ), 1e-300))
    scaled = JtJ / np.outer(norms, norms)
    condition = float(np.linalg.cond(scaled))
    try:
        cov = s2 * np.linalg.inv(scaled) / np.outer(norms, norms)
    except np.linalg.LinAlgError:
        cov = np.full((p, p), np.inf)
    return cov, condition


def diagnose(world_mm: np.ndarray, pixels_px: np.ndarray, calibration: Calibration,
             free: np.ndarray, weights: np.ndarray, method: str,
             warnings: list[str]) -> Diagnostics:
    """Covariance, corr(f, Tz), condition number, tilt and the degeneracy warning.

    The covariance is ``s^2 (J^T W J)^-1`` of the distorted-pixel residuals over the free
    parameters (:func:`weighted_covariance`). For the basic calibration (pose from Stage 1,
    not from the likelihood) it is the first-order approximation at that estimate; the
    free set is then R, T, f, kappa1.

    Parameters
    ----------
    world_mm : ndarray, shape (N, 3)
        Target points [mm].
    pixels_px : ndarray, shape (N, 2)
        Observed pixels [px].
    calibration : Calibration
        The estimate.
    free : ndarray of bool, shape (11,)
        Which parameters were estimated.
    weights : ndarray, shape (N,)
        Point weights of the last fit (0: rejected).
    method : str
        ``"basic"``, ``"full"`` or ``"fixed-f"`` (no degeneracy warning with ``"fixed-f"``).
    warnings : list of str
        Warnings so far; the degeneracy warning is appended to a copy.

    Returns
    -------
    Diagnostics
    """
    n = world_mm.shape[0]
    x = calibration.parameter_vector
    jac = nlp.residual_jacobian(n)
    r, J = jac(x, world_mm, pixels_px, [calibration.camera.dpx_mm, calibration.camera.dy_mm,
                                        calibration.sx])
    cov, condition = weighted_covariance(np.asarray(r).ravel(), np.asarray(J)[:, free],
                                         weights)
    names = tuple(name for name, keep in zip(PARAMETER_NAMES, free, strict=True) if keep)
    corr = math.nan
    if "f_mm" in names and "Tz_mm" in names:
        i, j = names.index("f_mm"), names.index("Tz_mm")
        corr = float(cov[i, j] / math.sqrt(cov[i, i] * cov[j, j]))
    tilt = tilt_deg(calibration.R)
    degenerate = is_degenerate(tilt, corr)
    warnings = list(warnings)
    if degenerate and method not in ("fixed-f", "homography"):
        warnings.append(
            f"degenerate geometry: target tilt {tilt:.1f} deg, corr(f, Tz) = {corr:.6f}; "
            "f and Tz are not separately observable (Tz/f is); hold f at a known value "
            "(camera f_mm) for a reliable f")
    return Diagnostics(names, cov, corr, condition, tilt, degenerate, tuple(warnings),
                       weights > 0, method)


def homography_fallback(world_mm: np.ndarray, pixels_px: np.ndarray,
                        camera: CameraConstants, robust: Robust, tilt: float
                        ) -> HomographyCalibration:
    """The floor homography plus kappa1, with the reason as the first warning.

    Parameters
    ----------
    world_mm : ndarray, shape (N, 3)
        Target points [mm].
    pixels_px : ndarray, shape (N, 2)
        Observed pixels [px].
    camera : CameraConstants
        Sensor constants.
    robust : {"none", "huber", "3sigma"}
        Robust re-weighting of the homography fit.
    tilt : float
        Target tilt that triggered the fallback [deg].

    Returns
    -------
    HomographyCalibration
    """
    logger.info("tilt %.1f deg: falling back to the homography model", tilt)
    reason = (f"degenerate geometry: target tilt {tilt:.1f} deg < "
              f"{DEGENERATE_TILT_DEG:g} deg, f and Tz are not separately observable; fitted "
              "the floor-to-image homography plus kappa1 instead (floor-level localisation "
              "only; give camera f_mm for marker heights)")
    return calibrate_homography(world_mm, pixels_px, camera, robust=robust, reason=reason,
                                tilt_deg=tilt)
