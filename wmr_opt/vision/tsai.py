"""Tsai's mono-view coplanar calibration (paper section 4.2) with a CasADi Stage 2.

Stage 1 (linear): the radial alignment constraint gives R, Tx, Ty (paper eq. 25).
Stage 2: a linear estimate of f and Tz with kappa1 = 0 (eq. 26), then the nonlinear
refinement of f, Tz, kappa1 as a CasADi/IPOPT NLP (the paper used steepest descent), or,
with ``stage2_solver="willson"``, by MINPACK ``lmdif`` with Willson's residuals and
tolerances (it stops slightly earlier in the flat f-Tz valley, where his ``ccal`` stops).
Optionally the full maximum-likelihood refinement of distorted-pixel residuals over R, T,
f, kappa1 (and kappa2, Cx, Cy). Diagnostics report the covariance, corr(f, Tz), the
condition number and the target tilt; when f and Tz are not separately observable (tilt
below ~15 deg) the calibration holds f at a given value, or fits the plane-to-image
homography plus kappa1 instead (:mod:`wmr_opt.vision.homography`).

The steps of Stage 1 and the linear Stage 2 follow Willson's reference implementation
(``cc_compute_U``, ``cc_compute_Tx_and_Ty``, ``cc_compute_R``,
``cc_compute_approximate_f_and_Tz``) so that its results are reproduced digit for digit.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np
from scipy.optimize import leastsq

from wmr_opt.errors import CalibrationError
from wmr_opt.vision import nlp
from wmr_opt.vision.homography import HomographyCalibration, calibrate_homography
from wmr_opt.vision.model import PARAMETER_NAMES, Calibration, Diagnostics, robust_weights
from wmr_opt.vision.sensor import (
    CameraConstants,
    distortion_ratio,
    orthonormalise,
    pixel_to_sensor,
    rotation_from_rpy,
    rpy_from_rotation,
)

logger = logging.getLogger(__name__)

Robust = Literal["none", "huber", "3sigma"]
Solver = Literal["lm", "ipopt"]
Stage2Solver = Literal["casadi", "willson"]

#: Below this tilt of the target plane [deg], f and Tz are treated as not separable.
DEGENERATE_TILT_DEG = 15.0
#: Above this |corr(f, Tz)| the calibration warns that f and Tz trade off.
DEGENERATE_CORR = 0.999
#: MINPACK ``lmdif`` settings of Willson's ``cal_main.h`` (v3.0b3) for the ``"willson"``
#: Stage 2: relative sum-of-squares tolerance ``ftol``, relative parameter tolerance
#: ``xtol``, orthogonality tolerance ``gtol`` (0: off), at most ``1000 n`` evaluations, the
#: forward-difference step from ``epsfcn`` (below machine epsilon, so ``sqrt(eps)``
#: relative), internal variable scaling (``mode = 1``) and the initial step bound ``factor``.
WILLSON_LMDIF = {"ftol": 1e-5, "xtol": 1e-7, "gtol": 0.0, "epsfcn": 1e-16, "factor": 100.0}

#: |Ty| below this fraction of the target's extent means the world origin lies too close
#: to the camera's y = 0 plane for Stage 1 (eq. 25 divides by Ty).
TY_RELATIVE_MIN = 0.05


@dataclass(frozen=True)
class Stage1Result:
    """Result of Stage 1: rotation and the first two translation components.

    Parameters
    ----------
    R : ndarray, shape (3, 3)
    Tx_mm, Ty_mm : float
    """

    R: np.ndarray
    Tx_mm: float
    Ty_mm: float


def check_points(world_mm: np.ndarray, pixels_px: np.ndarray, coplanar: bool = True
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Validate calibration points; return them as float arrays (N, 3) and (N, 2).

    Raises
    ------
    CalibrationError
        Fewer than 5 points, shapes that do not match, NaN or infinite values, all points
        on one line, or (``coplanar``) points not on one plane ``zw = const``.
    """
    world = np.asarray(world_mm, dtype=float)
    pixels = np.asarray(pixels_px, dtype=float)
    if world.ndim != 2 or world.shape[1] != 3:
        raise CalibrationError(f"world points must have shape (N, 3), got {world.shape}")
    if pixels.shape != (world.shape[0], 2):
        raise CalibrationError(f"pixels must have shape ({world.shape[0]}, 2) to match the "
                               f"world points, got {pixels.shape}")
    n = world.shape[0]
    if n < 5:
        raise CalibrationError(f"need at least 5 calibration points, got {n}")
    bad = ~(np.isfinite(world).all(axis=1) & np.isfinite(pixels).all(axis=1))
    if bad.any():
        raise CalibrationError(f"point(s) {np.flatnonzero(bad)[:10].tolist()} contain NaN "
                               "or infinite coordinates")
    extent = float(np.ptp(world, axis=0).max())
    if extent <= 0:
        raise CalibrationError("all calibration points coincide")
    if coplanar:
        z_spread = float(np.ptp(world[:, 2]))
        if z_spread > 1e-9 * max(extent, 1.0):
            raise CalibrationError(
                f"points are not coplanar: zw spans {z_spread:g} mm but the coplanar method "
                "needs every point in one plane zw = const")
    xy = world[:, :2] - world[:, :2].mean(axis=0)
    sv = np.linalg.svd(xy, compute_uv=False)
    if sv[1] <= 1e-9 * sv[0]:
        raise CalibrationError("calibration points are collinear; the target must span a "
                               "plane")
    return world, pixels


def stage1(world_mm: np.ndarray, sensor_d_mm: np.ndarray,
           weights: np.ndarray | None = None) -> Stage1Result:
    """Stage 1 of the coplanar method: R, Tx, Ty from the radial alignment constraint.

    Parameters
    ----------
    world_mm : ndarray, shape (N, 3)
        Target points with ``zw = 0`` [mm].
    sensor_d_mm : ndarray, shape (N, 2)
        Distorted sensor coordinates ``(Xd, Yd)``, centred on the image centre [mm].
    weights : ndarray, shape (N,), optional
        Point weights of the least squares (robust re-weighting).

    Returns
    -------
    Stage1Result
    """
    xw, yw = world_mm[:, 0], world_mm[:, 1]
    xd, yd = sensor_d_mm[:, 0], sensor_d_mm[:, 1]
    # eq. (25): [Yd xw, Yd yw, Yd, -Xd xw, -Xd yw] U = Xd, U = (r1, r2, Tx, r4, r5) / Ty
    M = np.column_stack([yd * xw, yd * yw, yd, -xd * xw, -xd * yw])
    b = xd.copy()
    if weights is not None:
        sw = np.sqrt(weights)
        M, b = M * sw[:, None], b * sw
    U, *_ = np.linalg.lstsq(M, b, rcond=None)
    r1p, r2p, txp, r4p, r5p = U
    eps = 1e-8
    if abs(r1p) < eps and abs(r2p) < eps:
        ty2 = 1.0 / (r4p ** 2 + r5p ** 2)
    elif abs(r4p) < eps and abs(r5p) < eps:
        ty2 = 1.0 / (r1p ** 2 + r2p ** 2)
    elif abs(r1p) < eps and abs(r4p) < eps:
        ty2 = 1.0 / (r2p ** 2 + r5p ** 2)
    elif abs(r2p) < eps and abs(r5p) < eps:
        ty2 = 1.0 / (r1p ** 2 + r4p ** 2)
    else:
        sr = r1p ** 2 + r2p ** 2 + r4p ** 2 + r5p ** 2
        det = r1p * r5p - r4p * r2p
        ty2 = (sr - math.sqrt(max(sr ** 2 - 4.0 * det ** 2, 0.0))) / (2.0 * det ** 2)
    if not (math.isfinite(ty2) and ty2 > 0):
        raise CalibrationError("Stage 1 failed: the radial alignment system is singular "
                               "(check the point correspondences)")
    # sign of Ty: the point farthest from the image centre must project into the same
    # quadrant of the (centred) sensor plane as it was observed
    far = int(np.argmax(xd * xd + yd * yd))
    ty = math.sqrt(ty2)
    x_far = (r1p * xw[far] + r2p * yw[far] + txp) * ty
    y_far = (r4p * xw[far] + r5p * yw[far] + 1.0) * ty
    if np.signbit(x_far) != np.signbit(xd[far]) or np.signbit(y_far) != np.signbit(yd[far]):
        ty = -ty
    r1, r2, r4, r5 = r1p * ty, r2p * ty, r4p * ty, r5p * ty
    r3 = math.sqrt(max(1.0 - r1 * r1 - r2 * r2, 0.0))
    r6 = math.sqrt(max(1.0 - r4 * r4 - r5 * r5, 0.0))
    if not np.signbit(r1 * r4 + r2 * r5):
        r6 = -r6
    r7 = r2 * r6 - r3 * r5
    r8 = r3 * r4 - r1 * r6
    r9 = r1 * r5 - r2 * r4
    R = orthonormalise(np.array([[r1, r2, r3], [r4, r5, r6], [r7, r8, r9]]))
    return Stage1Result(R, float(txp * ty), float(ty))


def stage2_linear(world_mm: np.ndarray, sensor_d_mm: np.ndarray, s1: Stage1Result,
                  weights: np.ndarray | None = None) -> tuple[float, float]:
    """Approximate f and Tz ignoring distortion (paper eq. 26).

    Solves ``[y_i, -Yd_i] (f, Tz)^T = w_i Yd_i`` with ``y_i = r4 xw + r5 yw + Ty`` and
    ``w_i = r7 xw + r8 yw`` in least squares.

    Returns
    -------
    (f_mm, Tz_mm) : tuple of float
    """
    R = s1.R
    xw, yw = world_mm[:, 0], world_mm[:, 1]
    yd = sensor_d_mm[:, 1]
    y = R[1, 0] * xw + R[1, 1] * yw + s1.Ty_mm
    w = R[2, 0] * xw + R[2, 1] * yw
    M = np.column_stack([y, -yd])
    b = w * yd
    if weights is not None:
        sw = np.sqrt(weights)
        M, b = M * sw[:, None], b * sw
    (f, tz), *_ = np.linalg.lstsq(M, b, rcond=None)
    return float(f), float(tz)


def flip_handedness(s1: Stage1Result) -> Stage1Result:
    """The other solution of the rotation: negate r3, r6, r7, r8 (used when f < 0)."""
    R = s1.R.copy()
    R[0, 2], R[1, 2], R[2, 0], R[2, 1] = -R[0, 2], -R[1, 2], -R[2, 0], -R[2, 1]
    return Stage1Result(R, s1.Tx_mm, s1.Ty_mm)


def refine_f_tz_kappa(world_mm: np.ndarray, sensor_d_mm: np.ndarray, s1: Stage1Result,
                      f0_mm: float, tz0_mm: float, dpx_mm: float,
                      weights: np.ndarray | None = None,
                      fixed_f_mm: float | None = None,
                      solver: Stage2Solver = "casadi") -> tuple[float, float, float]:
    """Stage 2, step 5: f, Tz, kappa1 minimising Willson's objective.

    The objective is the (weighted) sum over points of the squared undistorted sensor-plane
    error ``|f (xc, yc) / (w + Tz) - (Xd, Yd)(1 + kappa1 r^2)|^2``. On a target nearly
    parallel to the image it is almost flat along ``Tz / f = const``, so where an optimiser
    stops in that valley decides f and Tz (not Tz / f, R, Tx, Ty or the residuals' mean):

    * ``"casadi"`` (default): the CasADi/IPOPT NLP :func:`~wmr_opt.vision.nlp.basic_solver`
      with exact derivatives and a tight tolerance, i.e. the bottom of the valley;
    * ``"willson"``: MINPACK ``lmdif`` (Levenberg-Marquardt with a forward-difference
      Jacobian, through :func:`scipy.optimize.leastsq`) on one residual per point - the
      Euclidean error ``hypot(ex, ey)`` -, with the tolerances :data:`WILLSON_LMDIF` of
      Willson's ``ccal``. It stops where his program stops (``ftol`` = 1e-5 relative on the
      sum of squares), slightly up the valley, and so reproduces his printed f, Tz, kappa1
      and error statistics.

    Parameters
    ----------
    world_mm, sensor_d_mm : ndarray
        As :func:`stage1`.
    s1 : Stage1Result
        Rotation and Tx, Ty from Stage 1.
    f0_mm, tz0_mm : float
        Initial guess (from :func:`stage2_linear`) [mm]; kappa1 starts at 0.
    dpx_mm : float
        Pixel pitch used to express the objective in px^2.
    weights : ndarray, optional
        Point weights.
    fixed_f_mm : float, optional
        Hold f at this value [mm].
    solver : {"casadi", "willson"}
        Which optimiser (see above).

    Returns
    -------
    (f_mm, Tz_mm, kappa1_per_mm2)

    Raises
    ------
    CalibrationError
        Unknown ``solver``.
    """
    if solver not in ("casadi", "willson"):
        raise CalibrationError(f"stage2_solver: expected 'casadi' or 'willson', got "
                               f"{solver!r}")
    n = world_mm.shape[0]
    R = s1.R
    xw, yw, zw = world_mm.T
    xc = R[0, 0] * xw + R[0, 1] * yw + R[0, 2] * zw + s1.Tx_mm
    yc = R[1, 0] * xw + R[1, 1] * yw + R[1, 2] * zw + s1.Ty_mm
    w = R[2, 0] * xw + R[2, 1] * yw + R[2, 2] * zw
    xd, yd = sensor_d_mm[:, 0], sensor_d_mm[:, 1]
    wts = np.ones(n) if weights is None else np.asarray(weights, dtype=float)
    r2max = float(np.max(xd * xd + yd * yd))
    f_init = fixed_f_mm if fixed_f_mm is not None else f0_mm
    if fixed_f_mm is not None:
        tz0_mm = tz0_mm * fixed_f_mm / f0_mm if f0_mm > 0 else tz0_mm
    x0 = np.array([f_init, tz0_mm, 0.0])
    if solver == "willson":
        return _stage2_lmdif(xc, yc, w, xd, yd, wts, x0, fixed_f_mm is not None)
    scale = np.array([abs(f_init), abs(tz0_mm), 1.0 / max(r2max, 1e-12)])
    p = np.concatenate([xc, yc, w, xd, yd, wts, x0, scale, [dpx_mm]])
    lbx = np.full(3, -np.inf)
    ubx = np.full(3, np.inf)
    if fixed_f_mm is not None:
        lbx[0] = ubx[0] = 0.0
    solver = nlp.basic_solver(n)
    sol = solver(x0=np.zeros(3), p=p, lbx=lbx, ubx=ubx)
    nlp.check_status(solver, "Stage-2")
    x = x0 + scale * np.asarray(sol["x"]).ravel()
    return float(x[0]), float(x[1]), float(x[2])


def _stage2_lmdif(xc: np.ndarray, yc: np.ndarray, w: np.ndarray, xd: np.ndarray,
                  yd: np.ndarray, weights: np.ndarray, x0: np.ndarray, fix_f: bool
                  ) -> tuple[float, float, float]:
    """Willson's ``cc_compute_exact_f_and_Tz``: MINPACK ``lmdif`` on per-point errors.

    Parameters
    ----------
    xc, yc, w : ndarray, shape (N,)
        Camera coordinates from Stage 1 without Tz [mm].
    xd, yd : ndarray, shape (N,)
        Distorted sensor coordinates [mm].
    weights : ndarray, shape (N,)
        Point weights (each residual is multiplied by the square root).
    x0 : ndarray, shape (3,)
        Start (f [mm], Tz [mm], kappa1 [1/mm^2]); Willson: the linear f, Tz and kappa1 = 0.
    fix_f : bool
        Hold f at ``x0[0]`` and estimate Tz, kappa1 only.

    Returns
    -------
    (f_mm, Tz_mm, kappa1_per_mm2)
    """
    r2 = xd * xd + yd * yd
    sw = np.sqrt(weights)

    def errors(p: np.ndarray) -> np.ndarray:
        f, tz, k1 = (x0[0], p[0], p[1]) if fix_f else (p[0], p[1], p[2])
        factor = 1.0 + k1 * r2
        return sw * np.hypot(f * xc / (w + tz) - xd * factor, f * yc / (w + tz) - yd * factor)

    start = x0[1:] if fix_f else x0
    x, _, _, message, info = leastsq(errors, start, full_output=True,
                                     maxfev=1000 * start.size, **WILLSON_LMDIF)
    if info not in (1, 2, 3, 4):
        logger.warning("Stage-2 lmdif: %s (info %d)", message.strip(), info)
    logger.debug("Stage-2 lmdif: info %d, %s", info, message.strip())
    if fix_f:
        return float(x0[0]), float(x[0]), float(x[1])
    return float(x[0]), float(x[1]), float(x[2])


def refine_full(world_mm: np.ndarray, pixels_px: np.ndarray, camera: CameraConstants,
                x0: np.ndarray, free: np.ndarray, sx: float = 1.0,
                weights: np.ndarray | None = None, solver: Solver = "lm") -> np.ndarray:
    """Maximum-likelihood refinement of distorted-pixel residuals.

    Two solvers minimise the same weighted sum of squared distorted-pixel residuals:
    ``"lm"`` (default) - Levenberg-Marquardt on the CasADi residual Jacobian
    (:func:`~wmr_opt.vision.nlp.residual_jacobian_at`), and ``"ipopt"`` - the CasADi NLP
    :func:`~wmr_opt.vision.nlp.full_solver` with its exact Hessian. Both are built once per
    point count.

    Parameters
    ----------
    world_mm : ndarray, shape (N, 3)
        Target points [mm].
    pixels_px : ndarray, shape (N, 2)
        Observed pixels [px].
    camera : CameraConstants
        Sensor constants.
    x0 : ndarray, shape (11,)
        Initial parameters in the order of :data:`~wmr_opt.vision.model.PARAMETER_NAMES`.
    free : ndarray of bool, shape (11,)
        Which parameters are estimated (the others are held at ``x0``).
    sx : float
        Horizontal scale factor.
    weights : ndarray, shape (N,), optional
        Point weights.
    solver : {"lm", "ipopt"}
        Which optimiser.

    Returns
    -------
    ndarray, shape (11,)
        Refined parameters.
    """
    if solver == "lm":
        return _levenberg_marquardt(world_mm, pixels_px, camera, x0, free, sx, weights)
    if solver != "ipopt":
        raise CalibrationError(f"solver: expected 'lm' or 'ipopt', got {solver!r}")
    n = world_mm.shape[0]
    wts = np.ones(n) if weights is None else np.asarray(weights, dtype=float)
    sensor = pixel_to_sensor(pixels_px, camera, x0[9], x0[10], sx)
    r2max = max(float(np.max(np.sum(sensor ** 2, axis=1))), 1e-12)
    scale = np.array([1.0, 1.0, 1.0, abs(x0[5]), abs(x0[5]), abs(x0[5]), abs(x0[6]),
                      1.0 / r2max, 1.0 / r2max ** 2, 1.0, 1.0])
    p = np.concatenate([world_mm.T.ravel(), pixels_px.T.ravel(), wts, x0, scale,
                        [camera.dpx_mm, camera.dy_mm, sx]])
    lbx = np.where(free, -np.inf, 0.0)
    ubx = np.where(free, np.inf, 0.0)
    solver = nlp.full_solver(n)
    sol = solver(x0=np.zeros(nlp.N_FULL), p=p, lbx=lbx, ubx=ubx)
    nlp.check_status(solver, "full-refinement")
    return x0 + scale * np.asarray(sol["x"]).ravel()


def _levenberg_marquardt(world: np.ndarray, pixels: np.ndarray, camera: CameraConstants,
                        x0: np.ndarray, free: np.ndarray, sx: float,
                        weights: np.ndarray | None, max_iter: int = 100) -> np.ndarray:
    """Levenberg-Marquardt (Marquardt's diagonal scaling) of the full refinement."""
    n = world.shape[0]
    jac = nlp.residual_jacobian_at(n)
    consts = [camera.dpx_mm, camera.dy_mm, sx]
    w2 = np.ones(2 * n) if weights is None else np.concatenate([weights, weights])
    world_dm, pixels_dm = ca.DM(world), ca.DM(pixels)

    dpx, dy = camera.dpx_mm, camera.dy_mm
    measured = pixels.T.ravel()

    def residual(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals (all X, then all Y) [px] and the distortion ratio at ``x``."""
        cam = world @ rotation_from_rpy(x[0], x[1], x[2]).T + x[3:6]
        sensor_u = x[6] * cam[:, :2] / cam[:, 2:3]
        s = distortion_ratio(sensor_u, x[7], x[8])
        predicted = np.concatenate([sx * s[:, 0] * sensor_u[:, 0] / dpx + x[9],
                                    s[:, 0] * sensor_u[:, 1] / dy + x[10]])
        return predicted - measured, s[:, 0]

    def cost_of(r: np.ndarray) -> float:
        c = float(np.sum(w2 * r * r))
        return c if np.isfinite(c) else np.inf

    x = np.asarray(x0, dtype=float).copy()
    r, s0 = residual(x)
    cost = cost_of(r)
    if not np.isfinite(cost):
        raise CalibrationError("full refinement: the initial estimate projects points "
                               "beyond the distortion fold (check the data)")
    lam = 1e-6
    for _ in range(max_iter):
        J = jac(x, world_dm, pixels_dm, consts, s0).full()[:, free]
        A = J.T @ (J * w2[:, None])
        g = J.T @ (w2 * r)
        d = np.maximum(np.diag(A), 1e-300)
        improved = False
        while lam < 1e12:
            try:
                delta = np.linalg.solve(A + lam * np.diag(d), -g)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            x_new = x.copy()
            x_new[free] += delta
            r_new, s_new = residual(x_new)
            cost_new = cost_of(r_new)
            if cost_new < cost:
                improved = True
                break
            lam *= 10.0
        if not improved:
            break
        decrease = cost - cost_new
        x, r, s0, cost = x_new, r_new, s_new, cost_new
        lam = max(lam * 0.1, 1e-12)
        # a relative decrease of 1e-10 moves the parameters by ~1e-4 of their std
        if decrease <= 1e-10 * cost or np.max(np.abs(delta) * np.sqrt(d)) <= 1e-9 * max(
                float(np.sqrt(cost)), 1e-12):
            break
    return x


def diagnose(world_mm: np.ndarray, pixels_px: np.ndarray, calibration: Calibration,
             free: np.ndarray, weights: np.ndarray, method: str,
             warnings: list[str]) -> Diagnostics:
    """Covariance, corr(f, Tz), condition number, tilt and the degeneracy warning.

    The covariance is ``s^2 (J^T W J)^-1`` of the distorted-pixel residuals over the free
    parameters, with ``s^2 = sum(w e^2) / (2 n - p)`` (the n - p correction; n counts the
    points kept, 2 residuals each). For the basic calibration (pose from Stage 1, not from
    the likelihood) it is the first-order approximation at that estimate; the free set is
    then R, T, f, kappa1.
    """
    n = world_mm.shape[0]
    x = calibration.parameter_vector
    jac = nlp.residual_jacobian(n)
    r, J = jac(x, world_mm, pixels_px, [calibration.camera.dpx_mm, calibration.camera.dy_mm,
                                        calibration.sx])
    r = np.asarray(r).ravel()
    J = np.asarray(J)[:, free]
    w2 = np.concatenate([weights, weights])
    n_used = int(np.count_nonzero(weights > 0))
    p = int(np.count_nonzero(free))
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
    names = tuple(name for name, keep in zip(PARAMETER_NAMES, free, strict=True) if keep)
    corr = math.nan
    if "f_mm" in names and "Tz_mm" in names:
        i, j = names.index("f_mm"), names.index("Tz_mm")
        corr = float(cov[i, j] / math.sqrt(cov[i, i] * cov[j, j]))
    tilt = math.degrees(math.acos(min(abs(calibration.R[2, 2]), 1.0)))
    degenerate = tilt < DEGENERATE_TILT_DEG or (math.isfinite(corr)
                                                 and abs(corr) > DEGENERATE_CORR)
    warnings = list(warnings)
    if degenerate and method not in ("fixed-f", "homography"):
        warnings.append(
            f"degenerate geometry: target tilt {tilt:.1f} deg, corr(f, Tz) = {corr:.6f}; "
            "f and Tz are not separately observable (Tz/f is); hold f at a known value "
            "(camera f_mm) for a reliable f")
    return Diagnostics(names, cov, corr, condition, tilt, degenerate, tuple(warnings),
                       weights > 0, method)


def _shift_for_ty(world: np.ndarray, sensor: np.ndarray) -> np.ndarray:
    """World-origin shift (in the target plane) that keeps Ty away from zero."""
    far = int(np.argmax(np.abs(sensor[:, 1])))
    return np.array([world[far, 0], world[far, 1], 0.0])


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
    n = world.shape[0]
    if fixed_f_mm is None:
        fixed_f_mm = camera.f_mm
    warnings: list[str] = []
    sx = camera.sx
    sensor = pixel_to_sensor(pixels, camera, camera.Cx_px, camera.Cy_px, sx)
    shift = np.array([0.0, 0.0, world[0, 2]])
    extent = float(np.ptp(world[:, :2], axis=0).max())
    weights = np.ones(n)
    calib: Calibration | None = None
    method = "basic"
    for iteration in range(12):
        s1 = stage1(world - shift, sensor, weights)
        if abs(s1.Ty_mm) < TY_RELATIVE_MIN * extent and iteration == 0:
            new_shift = _shift_for_ty(world, sensor)
            new_shift[2] = shift[2]
            s1_try = stage1(world - new_shift, sensor, weights)
            if abs(s1_try.Ty_mm) < TY_RELATIVE_MIN * extent:
                raise CalibrationError(
                    f"Ty = {s1.Ty_mm:.3g} mm: the world origin lies on the camera's y = 0 "
                    "plane and moving it did not help; choose another origin")
            warnings.append(
                f"world origin near the optical axis (Ty = {s1.Ty_mm:.3g} mm); Stage 1 was "
                f"solved with the origin moved to ({new_shift[0]:g}, {new_shift[1]:g}) mm")
            shift, s1 = new_shift, s1_try
        tilt_stage1 = math.degrees(math.acos(min(abs(s1.R[2, 2]), 1.0)))
        if (iteration == 0 and fallback and fixed_f_mm is None
                and tilt_stage1 < DEGENERATE_TILT_DEG):
            return _homography_fallback(world, pixels, camera, robust, tilt_stage1)
        local = world - shift
        f0, tz0 = stage2_linear(local, sensor, s1, weights)
        if f0 < 0:
            logger.debug("Stage 2: f = %.6g < 0, trying the other rotation solution", f0)
            s1 = flip_handedness(s1)
            f0, tz0 = stage2_linear(local, sensor, s1, weights)
            if f0 < 0:
                raise CalibrationError("possible handedness problem with the data: f < 0 "
                                       "for both rotation solutions")
        f, tz, k1 = refine_f_tz_kappa(local, sensor, s1, f0, tz0, camera.dpx_mm, weights,
                                      fixed_f_mm, stage2_solver)
        T = np.array([s1.Tx_mm, s1.Ty_mm, tz]) - s1.R @ shift
        calib = Calibration(camera, s1.R, T, f, k1, 0.0, camera.Cx_px, camera.Cy_px, sx)
        method = "fixed-f" if fixed_f_mm is not None else "basic"
        if full:
            free = _free_mask(full=True, free_centre=free_centre, kappa2=kappa2,
                              fixed_f=fixed_f_mm is not None)
            x = refine_full(world, pixels, camera, calib.parameter_vector, free, sx, weights,
                            solver)
            calib = Calibration.from_parameter_vector(camera, x, sx)
            method = "fixed-f" if fixed_f_mm is not None else "full"
        if robust == "none":
            break
        new_weights = robust_weights(calib.distorted_errors_px(world, pixels), robust)
        if np.allclose(new_weights, weights, atol=1e-6, rtol=0):
            break
        weights = new_weights
    assert calib is not None
    if robust == "3sigma" and np.any(weights == 0):
        warnings.append(f"rejected {int(np.sum(weights == 0))} point(s) beyond 3 sigma: "
                        f"{np.flatnonzero(weights == 0)[:20].tolist()}")
    free = _free_mask(full=full, free_centre=free_centre and full, kappa2=kappa2 and full,
                      fixed_f=fixed_f_mm is not None)
    diverged = not (np.all(np.isfinite(calib.parameter_vector)) and calib.f_mm > 0
                    and np.all(calib.world_to_camera(world)[:, 2] > 0))
    if diverged:
        if fallback and fixed_f_mm is None:
            return _homography_fallback(world, pixels, camera, robust,
                                        math.degrees(math.acos(min(abs(calib.R[2, 2]), 1.0))))
        raise CalibrationError(f"calibration diverged (f = {calib.f_mm:g} mm, Tz = "
                               f"{calib.T_mm[2]:g} mm, or target points behind the camera)")
    diagnostics = diagnose(world, pixels, calib, free, weights, method, warnings)
    calib = calib.with_diagnostics(diagnostics)
    if fallback and fixed_f_mm is None and diagnostics.tilt_deg < DEGENERATE_TILT_DEG:
        return _homography_fallback(world, pixels, camera, robust, diagnostics.tilt_deg)
    rx, ry, rz = rpy_from_rotation(calib.R)
    logger.info("calibrated (%s): f %.4f mm, Tz %.3f mm, kappa1 %.4g, R angles %.3f %.3f "
                "%.3f deg", method, calib.f_mm, calib.T_mm[2], calib.kappa1_per_mm2,
                math.degrees(rx), math.degrees(ry), math.degrees(rz))
    return calib


def _homography_fallback(world: np.ndarray, pixels: np.ndarray, camera: CameraConstants,
                         robust: Robust, tilt_deg: float) -> HomographyCalibration:
    """The floor homography plus kappa1, with the reason as the first warning."""
    logger.info("tilt %.1f deg: falling back to the homography model", tilt_deg)
    reason = (f"degenerate geometry: target tilt {tilt_deg:.1f} deg < "
              f"{DEGENERATE_TILT_DEG:g} deg, f and Tz are not separately observable; fitted "
              "the floor-to-image homography plus kappa1 instead (floor-level localisation "
              "only; give camera f_mm for marker heights)")
    return calibrate_homography(world, pixels, camera, robust=robust, reason=reason,
                                tilt_deg=tilt_deg)


def _free_mask(full: bool, free_centre: bool, kappa2: bool, fixed_f: bool) -> np.ndarray:
    """Which of the 11 parameters are estimated."""
    free = np.ones(nlp.N_FULL, dtype=bool)
    free[8] = kappa2
    free[9] = free[10] = free_centre
    if fixed_f:
        free[6] = False
    return free
