"""Full maximum-likelihood refinement of Tsai's model on distorted-pixel residuals.

All 11 parameters (Rx, Ry, Rz, T, f, kappa1, kappa2, Cx, Cy; see
:data:`~wmr_opt.vision.model.PARAMETER_NAMES`), any subset held fixed, by
Levenberg-Marquardt on the CasADi residual Jacobian or by the CasADi/IPOPT NLP.
"""

from __future__ import annotations

from typing import Literal

import casadi as ca
import numpy as np

from wmr_opt.errors import CalibrationError
from wmr_opt.vision import nlp
from wmr_opt.vision.sensor import (
    CameraConstants,
    distortion_ratio,
    pixel_to_sensor,
    rotation_from_rpy,
)

Solver = Literal["lm", "ipopt"]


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


