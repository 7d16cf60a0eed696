"""Stage 1 of Tsai's coplanar method: R, Tx, Ty from the radial alignment constraint.

The steps follow Willson's reference implementation (``cc_compute_U``,
``cc_compute_Tx_and_Ty``, ``cc_compute_R``) so that its results are reproduced digit for
digit. Also here: the validation of the calibration points, the other rotation solution
(used when Stage 2 finds f < 0) and the move of the world origin off the camera's
``y = 0`` plane (Stage 1 divides by Ty).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wmr_opt.errors import CalibrationError
from wmr_opt.vision.sensor import orthonormalise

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


def flip_handedness(s1: Stage1Result) -> Stage1Result:
    """The other solution of the rotation: negate r3, r6, r7, r8 (used when f < 0)."""
    R = s1.R.copy()
    R[0, 2], R[1, 2], R[2, 0], R[2, 1] = -R[0, 2], -R[1, 2], -R[2, 0], -R[2, 1]
    return Stage1Result(R, s1.Tx_mm, s1.Ty_mm)


def shift_for_ty(world_mm: np.ndarray, sensor_d_mm: np.ndarray) -> np.ndarray:
    """World-origin shift (in the target plane) that keeps Ty away from zero.

    Parameters
    ----------
    world_mm : ndarray, shape (N, 3)
        Target points [mm].
    sensor_d_mm : ndarray, shape (N, 2)
        Distorted sensor coordinates, centred on the image centre [mm].

    Returns
    -------
    ndarray, shape (3,)
        The target point seen farthest from the image centre along the sensor's y axis,
        with ``z = 0`` [mm].
    """
    far = int(np.argmax(np.abs(sensor_d_mm[:, 1])))
    return np.array([world_mm[far, 0], world_mm[far, 1], 0.0])
