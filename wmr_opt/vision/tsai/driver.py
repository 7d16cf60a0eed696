"""The Tsai calibration driver: Stage 1, Stage 2, the full refinement, robust loops.

:func:`calibrate` validates the points, solves Stage 1 (moving the world origin off the
camera's ``y = 0`` plane when needed), Stage 2, optionally the full maximum-likelihood
refinement, repeats these with robust weights, checks the result and attaches the
diagnostics - or returns the homography fallback for a target nearly parallel to the image.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from wmr_opt.errors import CalibrationError
from wmr_opt.vision.homography import HomographyCalibration
from wmr_opt.vision.model import Calibration, robust_weights
from wmr_opt.vision.sensor import CameraConstants, pixel_to_sensor, rpy_from_rotation
from wmr_opt.vision.tsai.diagnostics import (
    DEGENERATE_TILT_DEG,
    Robust,
    diagnose,
    homography_fallback,
    tilt_deg,
)
from wmr_opt.vision.tsai.refine import Solver, _free_mask, refine_full
from wmr_opt.vision.tsai.stage1 import (
    TY_RELATIVE_MIN,
    Stage1Result,
    check_points,
    shift_for_ty,
    stage1,
)
from wmr_opt.vision.tsai.stage2 import Stage2Solver, linear_f_tz, refine_f_tz_kappa

logger = logging.getLogger(__name__)

#: Most passes of the robust re-weighting (each pass: Stage 1, Stage 2, refinement).
ROBUST_MAX_PASSES = 12


def stage1_with_origin(world_mm: np.ndarray, sensor_d_mm: np.ndarray,
                       warnings: list[str]) -> tuple[Stage1Result, np.ndarray]:
    """Stage 1 with the world origin in the target plane, moved if Ty comes out near 0.

    Parameters
    ----------
    world_mm : ndarray, shape (N, 3)
        Target points [mm], all with the same ``zw``.
    sensor_d_mm : ndarray, shape (N, 2)
        Distorted sensor coordinates, centred on the nominal image centre [mm].
    warnings : list of str
        A warning is appended here when the origin is moved.

    Returns
    -------
    (Stage1Result, shift_mm (3,))
        Stage 1 of ``world_mm - shift_mm``; the shift is ``(0, 0, zw)`` unless the origin
        was moved (:func:`~wmr_opt.vision.tsai.stage1.shift_for_ty`).

    Raises
    ------
    CalibrationError
        |Ty| stays below :data:`~wmr_opt.vision.tsai.stage1.TY_RELATIVE_MIN` times the
        target's extent after the move.
    """
    shift = np.array([0.0, 0.0, world_mm[0, 2]])
    extent = float(np.ptp(world_mm[:, :2], axis=0).max())
    s1 = stage1(world_mm - shift, sensor_d_mm, np.ones(world_mm.shape[0]))
    if abs(s1.Ty_mm) >= TY_RELATIVE_MIN * extent:
        return s1, shift
    new_shift = shift_for_ty(world_mm, sensor_d_mm)
    new_shift[2] = shift[2]
    s1_try = stage1(world_mm - new_shift, sensor_d_mm, np.ones(world_mm.shape[0]))
    if abs(s1_try.Ty_mm) < TY_RELATIVE_MIN * extent:
        raise CalibrationError(
            f"Ty = {s1.Ty_mm:.3g} mm: the world origin lies on the camera's y = 0 "
            "plane and moving it did not help; choose another origin")
    warnings.append(
        f"world origin near the optical axis (Ty = {s1.Ty_mm:.3g} mm); Stage 1 was "
        f"solved with the origin moved to ({new_shift[0]:g}, {new_shift[1]:g}) mm")
    return s1_try, new_shift


def basic_calibration(world_mm: np.ndarray, sensor_d_mm: np.ndarray, s1: Stage1Result,
                      shift_mm: np.ndarray, camera: CameraConstants, weights: np.ndarray,
                      fixed_f_mm: float | None, stage2_solver: Stage2Solver) -> Calibration:
    """Stage 2 (linear, then f, Tz, kappa1) on a Stage-1 result: the basic calibration.

    Parameters
    ----------
    world_mm : ndarray, shape (N, 3)
        Target points [mm] in the world frame (not shifted).
    sensor_d_mm : ndarray, shape (N, 2)
        Distorted sensor coordinates, centred on the nominal image centre [mm].
    s1 : Stage1Result
        Stage 1 of ``world_mm - shift_mm``.
    shift_mm : ndarray, shape (3,)
        The origin used by Stage 1 [mm] (:func:`stage1_with_origin`).
    camera : CameraConstants
        Sensor constants (Cx, Cy, sx are held at their nominal values).
    weights : ndarray, shape (N,)
        Point weights.
    fixed_f_mm : float or None
        Hold f at this value [mm].
    stage2_solver : {"casadi", "willson"}
        See :func:`~wmr_opt.vision.tsai.stage2.refine_f_tz_kappa`.

    Returns
    -------
    Calibration
        In the world frame of ``world_mm`` (T corrected for the shift), kappa2 = 0.
    """
    local = world_mm - shift_mm
    s1, f0, tz0 = linear_f_tz(local, sensor_d_mm, s1, weights)
    f, tz, k1 = refine_f_tz_kappa(local, sensor_d_mm, s1, f0, tz0, camera.dpx_mm, weights,
                                  fixed_f_mm, stage2_solver)
    T = np.array([s1.Tx_mm, s1.Ty_mm, tz]) - s1.R @ shift_mm
    return Calibration(camera, s1.R, T, f, k1, 0.0, camera.Cx_px, camera.Cy_px, camera.sx)


def rejection_warning(weights: np.ndarray) -> str | None:
    """The warning listing the points rejected by 3-sigma re-weighting, or None.

    Parameters
    ----------
    weights : ndarray, shape (N,)
        Final point weights (0: rejected).

    Returns
    -------
    str or None
        The count and the first 20 indices of the rejected points.
    """
    rejected = np.flatnonzero(weights == 0)
    if rejected.size == 0:
        return None
    return (f"rejected {rejected.size} point(s) beyond 3 sigma: "
            f"{rejected[:20].tolist()}")


def has_diverged(calibration: Calibration, world_mm: np.ndarray) -> bool:
    """Whether a calibration is unphysical: non-finite, f <= 0 or points behind the camera.

    Parameters
    ----------
    calibration : Calibration
        The estimate.
    world_mm : ndarray, shape (N, 3)
        Target points [mm].

    Returns
    -------
    bool
    """
    return not (np.all(np.isfinite(calibration.parameter_vector)) and calibration.f_mm > 0
                and np.all(calibration.world_to_camera(world_mm)[:, 2] > 0))


def calibrate(world_mm: np.ndarray, pixels_px: np.ndarray, camera: CameraConstants, *,
              full: bool = False, free_centre: bool = True, kappa2: bool = False,
              robust: Robust = "none", fixed_f_mm: float | None = None,
              fallback: bool = True, solver: Solver = "lm",
              stage2_solver: Stage2Solver = "casadi"
              ) -> Calibration | HomographyCalibration:
    """Calibrate a camera from coplanar points by Tsai's method.

    Parameters
    ----------
    world_mm : ndarray, shape (N, 3)
        Target points [mm], all with the same ``zw``.
    pixels_px : ndarray, shape (N, 2)
        Their observed frame-buffer coordinates ``(Xf, Yf)`` [px].
    camera : CameraConstants
        Sensor constants; ``camera.f_mm`` (if set) holds f fixed unless ``fixed_f_mm``.
    full : bool
        After the basic calibration (f, Tz, kappa1), refine everything by maximum
        likelihood on distorted-pixel residuals.
    free_centre : bool
        With ``full``, estimate Cx, Cy too (as Willson's ``ccal_fo``).
    kappa2 : bool
        With ``full``, estimate a second radial term kappa2.
    robust : {"none", "huber", "3sigma"}
        Huber re-weighting or iterative 3-sigma point rejection.
    fixed_f_mm : float, optional
        Hold f at this value [mm] (overrides ``camera.f_mm``).
    fallback : bool
        When the target is nearly parallel to the image (tilt below
        :data:`DEGENERATE_TILT_DEG`) and no f is given, return the plane-to-image
        homography plus kappa1 (:class:`~wmr_opt.vision.homography.HomographyCalibration`)
        instead of an unobservable f.
    solver : {"lm", "ipopt"}
        Optimiser of the full refinement (see :func:`refine_full`).
    stage2_solver : {"casadi", "willson"}
        Optimiser of the nonlinear Stage 2 (f, Tz, kappa1; see :func:`refine_f_tz_kappa`):
        the better-converged CasADi NLP (default) or a faithful copy of Willson's MINPACK
        ``lmdif`` stopping rule, which reproduces his basic-calibration numbers.

    Returns
    -------
    Calibration or HomographyCalibration
        With :class:`~wmr_opt.vision.model.Diagnostics` attached.

    Raises
    ------
    CalibrationError
        Bad points (see :func:`check_points`), a handedness problem, or a world origin that
        cannot be moved off the optical axis.
    """
    world, pixels = check_points(world_mm, pixels_px, coplanar=True)
    if fixed_f_mm is None:
        fixed_f_mm = camera.f_mm
    hold_f = fixed_f_mm is not None
    warnings: list[str] = []
    sensor = pixel_to_sensor(pixels, camera, camera.Cx_px, camera.Cy_px, camera.sx)
    s1, shift = stage1_with_origin(world, sensor, warnings)
    if fallback and not hold_f and tilt_deg(s1.R) < DEGENERATE_TILT_DEG:
        return homography_fallback(world, pixels, camera, robust, tilt_deg(s1.R))
    method = "fixed-f" if hold_f else ("full" if full else "basic")
    refine_free = _free_mask(full=True, free_centre=free_centre, kappa2=kappa2,
                             fixed_f=hold_f)
    weights = np.ones(world.shape[0])
    for iteration in range(ROBUST_MAX_PASSES):
        if iteration > 0:
            s1 = stage1(world - shift, sensor, weights)
        calib = basic_calibration(world, sensor, s1, shift, camera, weights, fixed_f_mm,
                                  stage2_solver)
        if full:
            x = refine_full(world, pixels, camera, calib.parameter_vector, refine_free,
                            camera.sx, weights, solver)
            calib = Calibration.from_parameter_vector(camera, x, camera.sx)
        if robust == "none":
            break
        new_weights = robust_weights(calib.distorted_errors_px(world, pixels), robust)
        if np.allclose(new_weights, weights, atol=1e-6, rtol=0):
            break
        weights = new_weights
    free = _free_mask(full=full, free_centre=free_centre and full, kappa2=kappa2 and full,
                      fixed_f=hold_f)
    return _finish(world, pixels, calib, weights, free, method, warnings, robust, fallback)


def _finish(world: np.ndarray, pixels: np.ndarray, calib: Calibration, weights: np.ndarray,
            free: np.ndarray, method: str, warnings: list[str], robust: Robust,
            fallback: bool) -> Calibration | HomographyCalibration:
    """Check the final estimate, attach its diagnostics or fall back to the homography."""
    camera = calib.camera
    hold_f = method == "fixed-f"
    if robust == "3sigma" and (warning := rejection_warning(weights)) is not None:
        warnings.append(warning)
    if has_diverged(calib, world):
        if fallback and not hold_f:
            return homography_fallback(world, pixels, camera, robust, tilt_deg(calib.R))
        raise CalibrationError(f"calibration diverged (f = {calib.f_mm:g} mm, Tz = "
                               f"{calib.T_mm[2]:g} mm, or target points behind the camera)")
    diagnostics = diagnose(world, pixels, calib, free, weights, method, warnings)
    calib = calib.with_diagnostics(diagnostics)
    if fallback and not hold_f and diagnostics.tilt_deg < DEGENERATE_TILT_DEG:
        return homography_fallback(world, pixels, camera, robust, diagnostics.tilt_deg)
    rx, ry, rz = rpy_from_rotation(calib.R)
    logger.info("calibrated (%s): f %.4f mm, Tz %.3f mm, kappa1 %.4g, R angles %.3f %.3f "
                "%.3f deg", method, calib.f_mm, calib.T_mm[2], calib.kappa1_per_mm2,
                math.degrees(rx), math.degrees(ry), math.degrees(rz))
    return calib
