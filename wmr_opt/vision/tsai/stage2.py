"""Stage 2 of Tsai's coplanar method: f, Tz and kappa1 with R, Tx, Ty from Stage 1.

A linear estimate of f and Tz with kappa1 = 0 (paper eq. 26, Willson's
``cc_compute_approximate_f_and_Tz``), then the nonlinear refinement of f, Tz, kappa1: the
CasADi/IPOPT NLP (the paper used steepest descent), or, with ``solver="willson"``, MINPACK
``lmdif`` with Willson's residuals and tolerances (it stops slightly earlier in the flat
f-Tz valley, where his ``ccal`` stops).
"""

from __future__ import annotations

import logging
from typing import Literal

import numpy as np
from scipy.optimize import leastsq

from wmr_opt.errors import CalibrationError
from wmr_opt.vision import nlp
from wmr_opt.vision.tsai.stage1 import Stage1Result, flip_handedness

logger = logging.getLogger(__name__)

Stage2Solver = Literal["casadi", "willson"]

#: MINPACK ``lmdif`` settings of Willson's ``cal_main.h`` (v3.0b3) for the ``"willson"``
#: Stage 2: relative sum-of-squares tolerance ``ftol``, relative parameter tolerance
#: ``xtol``, orthogonality tolerance ``gtol`` (0: off), at most ``1000 n`` evaluations, the
#: forward-difference step from ``epsfcn`` (below machine epsilon, so ``sqrt(eps)``
#: relative), internal variable scaling (``mode = 1``) and the initial step bound ``factor``.
WILLSON_LMDIF = {"ftol": 1e-5, "xtol": 1e-7, "gtol": 0.0, "epsfcn": 1e-16, "factor": 100.0}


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
        As :func:`~wmr_opt.vision.tsai.stage1.stage1`.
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




def linear_f_tz(world_mm: np.ndarray, sensor_d_mm: np.ndarray, s1: Stage1Result,
                weights: np.ndarray | None = None) -> tuple[Stage1Result, float, float]:
    """:func:`stage2_linear`, on the other rotation solution if f comes out negative.

    Parameters
    ----------
    world_mm, sensor_d_mm : ndarray
        As :func:`~wmr_opt.vision.tsai.stage1.stage1` (origin already moved).
    s1 : Stage1Result
        Rotation and Tx, Ty from Stage 1.
    weights : ndarray, optional
        Point weights.

    Returns
    -------
    (Stage1Result, f_mm, Tz_mm)
        ``s1`` or its :func:`~wmr_opt.vision.tsai.stage1.flip_handedness`, and the linear
        f > 0 and Tz [mm].

    Raises
    ------
    CalibrationError
        f < 0 for both rotation solutions (a handedness problem with the data).
    """
    f0, tz0 = stage2_linear(world_mm, sensor_d_mm, s1, weights)
    if f0 < 0:
        logger.debug("Stage 2: f = %.6g < 0, trying the other rotation solution", f0)
        s1 = flip_handedness(s1)
        f0, tz0 = stage2_linear(world_mm, sensor_d_mm, s1, weights)
        if f0 < 0:
            raise CalibrationError("possible handedness problem with the data: f < 0 "
                                   "for both rotation solutions")
    return s1, f0, tz0
