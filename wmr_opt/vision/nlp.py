"""CasADi problems of the calibration, built once per point count and cached.

Two nonlinear programs (IPOPT) and one Jacobian function:

* :func:`basic_solver` - Tsai's Stage 2 (paper eq. 26, step 5): f, Tz, kappa1 with R, Tx, Ty
  from Stage 1 held, minimising Willson's undistorted sensor-plane error
  ``|f (x, y) / (w + Tz) - (Xd, Yd)(1 + kappa1 r^2)|^2`` (replaces steepest descent);
* :func:`full_solver` - the maximum-likelihood refinement: distorted-pixel residuals over
  Rx, Ry, Rz, T, f, kappa1, kappa2, Cx, Cy (variables are held fixed through equal bounds);
* :func:`residual_jacobian` - the distorted-pixel residual vector (2N) and its Jacobian
  with respect to all 11 parameters, for the covariance;
* :func:`residual_jacobian_at` - the same, given the distortion ratio ``s = rd / ru`` at the
  current point (one Newton step from it makes value and derivative exact there) - cheap
  enough for the Levenberg-Marquardt iterations of the full refinement.

Every problem takes its data as CasADi parameters, so a solver built for N points is
reused for every data set of N points. Variables are scaled: ``x = x0 + scale * z``.
Point weights (robust re-weighting, rejection) are parameters too.
"""

from __future__ import annotations

import functools
import logging

import casadi as ca

from wmr_opt.vision.sensor import DISTORTION_NEWTON_STEPS

logger = logging.getLogger(__name__)

#: Number of parameters of the full model (see ``model.PARAMETER_NAMES``).
N_FULL = 11

_IPOPT_OPTIONS = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": False,
    "ipopt.tol": 1e-10,
    "ipopt.acceptable_tol": 1e-8,
    "ipopt.acceptable_iter": 5,
    "ipopt.max_iter": 100,
}

#: IPOPT return statuses that mean "converged" for these small least-squares problems
#: (the last one: no further progress possible at machine precision near the optimum).
CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level",
             "Search_Direction_Becomes_Too_Small")


def check_status(solver: ca.Function, what: str) -> str:
    """Log a warning unless the last solve of ``solver`` converged; return the status."""
    status = str(solver.stats().get("return_status", "unknown"))
    if status not in CONVERGED:
        logger.warning("%s NLP: %s", what, status)
    return status


def _rpy_matrix(rx: ca.SX, ry: ca.SX, rz: ca.SX) -> list[ca.SX]:
    """Entries r1..r9 of ``Rz Ry Rx`` (Willson's convention)."""
    sa, c_a = ca.sin(rx), ca.cos(rx)
    sb, cb = ca.sin(ry), ca.cos(ry)
    sg, cg = ca.sin(rz), ca.cos(rz)
    return [cb * cg, cg * sa * sb - c_a * sg, sa * sg + c_a * cg * sb,
            cb * sg, sa * sb * sg + c_a * cg, c_a * sb * sg - cg * sa,
            -sb, cb * sa, c_a * cb]


def _distorted_pixel_residuals(x: ca.SX, world: ca.SX, pixels: ca.SX, consts: ca.SX,
                               s0: ca.SX | None = None) -> tuple[ca.SX, ca.SX]:
    """Predicted minus measured distorted pixels (X and Y residuals, each (n, 1)).

    ``x`` holds the 11 physical parameters; ``world`` is (n, 3) [mm], ``pixels`` (n, 2)
    [px], ``consts`` = (dpx, dy, sx). The distortion ratio ``s = rd / ru`` solves
    ``s (1 + k1 ru^2 s^2 + k2 ru^4 s^4) = 1``: by unrolled Newton steps from 1, or, given
    ``s0`` at its root, by one Newton step from ``s0`` (exact value and first derivative).
    """
    r = _rpy_matrix(x[0], x[1], x[2])
    tx, ty, tz, f, k1, k2, cx, cy = (x[i] for i in range(3, 11))
    xw, yw, zw = world[:, 0], world[:, 1], world[:, 2]
    xc = r[0] * xw + r[1] * yw + r[2] * zw + tx
    yc = r[3] * xw + r[4] * yw + r[5] * zw + ty
    zc = r[6] * xw + r[7] * yw + r[8] * zw + tz
    xu = f * xc / zc
    yu = f * yc / zc
    ru2 = xu * xu + yu * yu
    a = k1 * ru2
    b = k2 * ru2 * ru2
    s = ca.SX.ones(xu.shape) if s0 is None else s0
    for _ in range(DISTORTION_NEWTON_STEPS - 3 if s0 is None else 1):
        s2 = s * s
        s = s - (s * (1 + a * s2 + b * s2 * s2) - 1) / (1 + 3 * a * s2 + 5 * b * s2 * s2)
    dpx, dy, sx = consts[0], consts[1], consts[2]
    xf = sx * s * xu / dpx + cx
    yf = s * yu / dy + cy
    return xf - pixels[:, 0], yf - pixels[:, 1]


@functools.cache
def full_solver(n_points: int) -> ca.Function:
    """IPOPT solver of the full ML refinement for ``n_points`` points.

    Parameters of the solver (``p``), concatenated: world (3n, column-major by point
    coordinate), pixels (2n), weights (n), x0 (11), scale (11), (dpx, dy, sx).
    Objective: weighted mean squared distorted-pixel residual [px^2].
    """
    n = n_points
    z = ca.SX.sym("z", N_FULL)
    world = ca.SX.sym("world", n, 3)
    pixels = ca.SX.sym("pixels", n, 2)
    weights = ca.SX.sym("w", n)
    x0 = ca.SX.sym("x0", N_FULL)
    scale = ca.SX.sym("scale", N_FULL)
    consts = ca.SX.sym("consts", 3)
    x = x0 + scale * z
    ex, ey = _distorted_pixel_residuals(x, world, pixels, consts)
    objective = ca.dot(weights, ex * ex + ey * ey) / ca.sum1(weights)
    p = ca.vertcat(ca.vec(world), ca.vec(pixels), weights, x0, scale, consts)
    logger.debug("building full-refinement NLP for %d points", n)
    return ca.nlpsol(f"tsai_full_{n}", "ipopt", {"x": z, "p": p, "f": objective},
                     _IPOPT_OPTIONS)


@functools.cache
def basic_solver(n_points: int) -> ca.Function:
    """IPOPT solver of Tsai's Stage 2 (f, Tz, kappa1) for ``n_points`` points.

    Parameters (``p``): xc (n), yc (n), w (n) - camera coordinates without Tz from Stage 1
    [mm] -, Xd (n), Yd (n) [mm], weights (n), x0 (3), scale (3), dpx [mm].
    Objective: weighted mean squared undistorted sensor error, in px^2 (divided by dpx^2).
    """
    n = n_points
    z = ca.SX.sym("z", 3)
    xc, yc, w, xd, yd, weights = (ca.SX.sym(name, n) for name in
                                  ("xc", "yc", "w", "xd", "yd", "weights"))
    x0 = ca.SX.sym("x0", 3)
    scale = ca.SX.sym("scale", 3)
    dpx = ca.SX.sym("dpx")
    x = x0 + scale * z
    f, tz, k1 = x[0], x[1], x[2]
    factor = 1 + k1 * (xd * xd + yd * yd)
    ex = f * xc / (w + tz) - xd * factor
    ey = f * yc / (w + tz) - yd * factor
    objective = ca.dot(weights, ex * ex + ey * ey) / ca.sum1(weights) / (dpx * dpx)
    p = ca.vertcat(xc, yc, w, xd, yd, weights, x0, scale, dpx)
    logger.debug("building Stage-2 NLP for %d points", n)
    return ca.nlpsol(f"tsai_basic_{n}", "ipopt", {"x": z, "p": p, "f": objective},
                     _IPOPT_OPTIONS)


@functools.cache
def residual_jacobian(n_points: int) -> ca.Function:
    """``(x[11], world (n,3), pixels (n,2), consts[3]) -> (r[2n], J[2n x 11])`` [px]."""
    n = n_points
    x = ca.SX.sym("x", N_FULL)
    world = ca.SX.sym("world", n, 3)
    pixels = ca.SX.sym("pixels", n, 2)
    consts = ca.SX.sym("consts", 3)
    ex, ey = _distorted_pixel_residuals(x, world, pixels, consts)
    r = ca.vertcat(ex, ey)
    return ca.Function(f"tsai_jac_{n}", [x, world, pixels, consts],
                       [r, ca.jacobian(r, x)])


@functools.cache
def residual_jacobian_at(n_points: int) -> ca.Function:
    """``(x[11], world, pixels, consts[3], s0[n]) -> J[2n x 11]`` [px per unit].

    ``s0`` is the distortion ratio at ``x`` (computed numerically to machine precision);
    the residual itself is evaluated by the NumPy path of the model.
    """
    n = n_points
    x = ca.SX.sym("x", N_FULL)
    world = ca.SX.sym("world", n, 3)
    pixels = ca.SX.sym("pixels", n, 2)
    consts = ca.SX.sym("consts", 3)
    s0 = ca.SX.sym("s0", n)
    ex, ey = _distorted_pixel_residuals(x, world, pixels, consts, s0)
    r = ca.vertcat(ex, ey)
    return ca.Function(f"tsai_jac_at_{n}", [x, world, pixels, consts, s0],
                       [ca.densify(ca.jacobian(r, x))])


@functools.cache
def homography_solver(n_points: int) -> ca.Function:
    """IPOPT solver of the plane-to-image homography plus kappa1 (degenerate fallback).

    Variables: the 8 free entries of ``H`` (``H[2,2] = 1``) mapping floor (x, y, 1) [mm]
    to undistorted sensor (Xu, Yu, 1) [mm], and kappa1; scaled as the other problems.
    Parameters: floor xy (2n), pixels (2n), weights (n), x0 (9), scale (9),
    (dpx, dy, sx, Cx, Cy). Objective: weighted mean squared distorted-pixel residual.
    """
    n = n_points
    z = ca.SX.sym("z", 9)
    floor = ca.SX.sym("floor", n, 2)
    pixels = ca.SX.sym("pixels", n, 2)
    weights = ca.SX.sym("w", n)
    x0 = ca.SX.sym("x0", 9)
    scale = ca.SX.sym("scale", 9)
    consts = ca.SX.sym("consts", 5)
    x = x0 + scale * z
    ex, ey = _homography_residuals(x, floor, pixels, consts)
    objective = ca.dot(weights, ex * ex + ey * ey) / ca.sum1(weights)
    p = ca.vertcat(ca.vec(floor), ca.vec(pixels), weights, x0, scale, consts)
    return ca.nlpsol(f"tsai_homography_{n}", "ipopt", {"x": z, "p": p, "f": objective},
                     _IPOPT_OPTIONS)


@functools.cache
def homography_jacobian(n_points: int) -> ca.Function:
    """``(x[9], floor (n,2), pixels (n,2), consts[5]) -> (r[2n], J[2n x 9])`` [px]."""
    n = n_points
    x = ca.SX.sym("x", 9)
    floor = ca.SX.sym("floor", n, 2)
    pixels = ca.SX.sym("pixels", n, 2)
    consts = ca.SX.sym("consts", 5)
    ex, ey = _homography_residuals(x, floor, pixels, consts)
    r = ca.vertcat(ex, ey)
    return ca.Function(f"tsai_hjac_{n}", [x, floor, pixels, consts], [r, ca.jacobian(r, x)])


def _homography_residuals(x: ca.SX, floor: ca.SX, pixels: ca.SX, consts: ca.SX
                          ) -> tuple[ca.SX, ca.SX]:
    h = [x[i] for i in range(8)]
    k1 = x[8]
    fx, fy = floor[:, 0], floor[:, 1]
    den = h[6] * fx + h[7] * fy + 1
    xu = (h[0] * fx + h[1] * fy + h[2]) / den
    yu = (h[3] * fx + h[4] * fy + h[5]) / den
    a = k1 * (xu * xu + yu * yu)
    s = ca.SX.ones(xu.shape)
    for _ in range(DISTORTION_NEWTON_STEPS - 3):
        s2 = s * s
        s = s - (s * (1 + a * s2) - 1) / (1 + 3 * a * s2)
    dpx, dy, sx, cx, cy = (consts[i] for i in range(5))
    return sx * s * xu / dpx + cx - pixels[:, 0], s * yu / dy + cy - pixels[:, 1]
