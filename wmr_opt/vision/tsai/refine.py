"""Full maximum-likelihood refinement of Tsai's model on distorted-pixel residuals.

All 11 parameters (Rx, Ry, Rz, T, f, kappa1, kappa2, Cx, Cy; see
:data:`~wmr_opt.vision.model.PARAMETER_NAMES`), any subset held fixed, by
Levenberg-Marquardt (:func:`scipy.optimize.least_squares`) on the CasADi residual Jacobian
or by the CasADi/IPOPT NLP.
"""

from __future__ import annotations

import logging
from typing import Literal

import casadi as ca
import numpy as np
from scipy.optimize import least_squares

from wmr_opt.errors import CalibrationError
from wmr_opt.vision import nlp
from wmr_opt.vision.sensor import (
    CameraConstants,
    distortion_ratio,
    pixel_to_sensor,
    rotation_from_rpy,
)

logger = logging.getLogger(__name__)

Solver = Literal["lm", "ipopt"]

#: Stopping tolerances of :func:`scipy.optimize.least_squares` in the full refinement:
#: relative change of the cost (``ftol``) and of the scaled parameters (``xtol``), and the
#: scaled gradient (``gtol``). Tighter than SciPy's defaults (1e-8): the refinement then
#: ends at the minimum to round-off (sum of squares within ~1e-13 px^2) in 3-7 Jacobians.
LEAST_SQUARES_TOLERANCES = {"ftol": 1e-12, "xtol": 1e-12, "gtol": 1e-12}
#: Residual [px] given to a point beyond the distortion fold at a trial step.
UNPROJECTABLE_RESIDUAL_PX = 1e8


def _free_mask(full: bool, free_centre: bool, kappa2: bool, fixed_f: bool) -> np.ndarray:
    """Which of the 11 parameters are estimated."""
    free = np.ones(nlp.N_FULL, dtype=bool)
    free[8] = kappa2
    free[9] = free[10] = free_centre
    if fixed_f:
        free[6] = False
    return free


def refine_full(world_mm: np.ndarray, pixels_px: np.ndarray, camera: CameraConstants,
                x0: np.ndarray, free: np.ndarray, sx: float = 1.0,
                weights: np.ndarray | None = None, solver: Solver = "lm") -> np.ndarray:
    """Maximum-likelihood refinement of distorted-pixel residuals.

    Two solvers minimise the same weighted sum of squared distorted-pixel residuals:
    ``"lm"`` (default) - Levenberg-Marquardt (:func:`scipy.optimize.least_squares`, MINPACK
    ``lmder``) on the CasADi residual Jacobian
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
        return _least_squares_refinement(world_mm, pixels_px, camera, x0, free, sx, weights)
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


def distorted_residuals(world_mm: np.ndarray, pixels_px: np.ndarray,
                        camera: CameraConstants, x: np.ndarray, sx: float = 1.0
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Predicted minus observed distorted pixels and the distortion ratio (NumPy model).

    Parameters
    ----------
    world_mm : ndarray, shape (N, 3)
        Target points [mm].
    pixels_px : ndarray, shape (N, 2)
        Observed pixels [px].
    camera : CameraConstants
        Sensor constants (pitch).
    x : ndarray, shape (11,)
        Parameters in the order of :data:`~wmr_opt.vision.model.PARAMETER_NAMES`.
    sx : float
        Horizontal scale factor.

    Returns
    -------
    (residuals (2N,) [px], ratio (N,))
        All X residuals, then all Y; ``ratio = rd / ru`` of each point (NaN for a point
        beyond the distortion fold, whose residuals are NaN too).
    """
    cam = world_mm @ rotation_from_rpy(x[0], x[1], x[2]).T + x[3:6]
    sensor_u = x[6] * cam[:, :2] / cam[:, 2:3]
    s = distortion_ratio(sensor_u, x[7], x[8])[:, 0]
    predicted = np.concatenate([sx * s * sensor_u[:, 0] / camera.dpx_mm + x[9],
                                s * sensor_u[:, 1] / camera.dy_mm + x[10]])
    return predicted - pixels_px.T.ravel(), s


def _least_squares_refinement(world: np.ndarray, pixels: np.ndarray,
                              camera: CameraConstants, x0: np.ndarray, free: np.ndarray,
                              sx: float, weights: np.ndarray | None) -> np.ndarray:
    """:func:`scipy.optimize.least_squares` on the free parameters, CasADi Jacobian.

    MINPACK ``lmder`` (Levenberg-Marquardt with its internal variable scaling) where there
    are at least as many residuals as free parameters, else the trust-region reflective
    method. A trial point beyond the distortion fold gets residuals of
    :data:`UNPROJECTABLE_RESIDUAL_PX`, so the step is rejected.
    """
    n = world.shape[0]
    jac_at = nlp.residual_jacobian_at(n)
    consts = [camera.dpx_mm, camera.dy_mm, sx]
    sw = np.ones(2 * n) if weights is None else np.sqrt(np.concatenate([weights, weights]))
    world_dm, pixels_dm = ca.DM(world), ca.DM(pixels)
    x_full = np.asarray(x0, dtype=float).copy()
    last: dict[str, object] = {}

    def evaluate(z: np.ndarray) -> dict[str, object]:
        """Parameters, weighted residuals and distortion ratio at ``z`` (last one cached)."""
        key = z.tobytes()
        if last.get("key") != key:
            x = x_full.copy()
            x[free] = z
            r, s = distorted_residuals(world, pixels, camera, x, sx)
            last.clear()
            last.update(key=key, x=x, r=sw * r, s=s)
        return last

    def residuals(z: np.ndarray) -> np.ndarray:
        r = evaluate(z)["r"]
        return np.where(np.isfinite(r), r, UNPROJECTABLE_RESIDUAL_PX)

    def jacobian(z: np.ndarray) -> np.ndarray:
        e = evaluate(z)
        if "J" not in e:
            J = jac_at(e["x"], world_dm, pixels_dm, consts, e["s"]).full()
            e["J"] = sw[:, None] * J[:, free]
        return e["J"]

    z0 = x_full[free]
    if not np.all(np.isfinite(evaluate(z0)["r"])):
        raise CalibrationError("full refinement: the initial estimate projects points "
                               "beyond the distortion fold (check the data)")
    method = "lm" if 2 * n >= z0.size else "trf"
    sol = least_squares(residuals, z0, jac=jacobian, method=method, x_scale="jac",
                        **LEAST_SQUARES_TOLERANCES)
    if not sol.success:
        logger.warning("full refinement (%s): %s", method, sol.message)
    logger.debug("full refinement (%s): %s, %d residual and %d Jacobian evaluations",
                 method, sol.message, sol.nfev, sol.njev)
    x_full[free] = sol.x
    return x_full
