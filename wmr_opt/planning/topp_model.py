"""Wheel speeds and torques of the robot along a path, affine in ``(s'', s'^2)``.

Derivation (EQUATIONS.md §1a). Let the axle midpoint follow a path ``P(s)`` whose
parameter ``s`` is (nearly) its arc length: ``sigma = |P'|`` is 1 up to the fitting error
of :class:`~wmr_opt.trajectory.ArcLengthPath` (a few 1e-3 on sharp turns), which is kept
exact here. With ``s(t)`` and the Verscheure et al. (2009) variables ``a = s''`` and
``b = s'^2``:

* forward speed ``v = sigma s'`` and ``dv/dt = sigma a + sigma' b`` with
  ``sigma' = P'.P'' / sigma``;
* yaw rate ``w = k s'`` with the heading rate per unit parameter
  ``k = (P' x P'') / sigma^2`` (the curvature times ``sigma``), and
  ``dw/dt = k a + k' b`` with ``k' = (P' x P3) / sigma^2 - 2 (P' x P'') (P'.P'') / sigma^4``
  (``P3`` the third derivative).

The reduced dynamics ``dv/dt = b1 (u1 + d1)``, ``dw/dt = b2 (u2 + d2)`` give the inputs
that make the plant follow the path exactly, with ``beta1 = 1/b1`` and ``beta2 = 1/b2``::

    u1 = beta1 (sigma a + sigma' b) - d1
    u2 = beta2 (k a + k' b) - d2

and the wheel torques ``tau1 = (u1 + u2)/2`` (right) and ``tau2 = (u1 - u2)/2`` (left)::

    tau_R = 1/2 (beta1 sigma + beta2 k) a + 1/2 (beta1 sigma' + beta2 k') b - 1/2 (d1 + d2)
    tau_L = 1/2 (beta1 sigma - beta2 k) a + 1/2 (beta1 sigma' - beta2 k') b - 1/2 (d1 - d2)

so each torque is ``c_a(s) a + c_b(s) b + o``, with coefficients fixed by the path and the
plant and an offset ``o`` fixed by the disturbance: affine in ``(a, b)``. (For a unit-speed
path ``sigma = 1``, ``sigma' = 0``, ``k`` is the curvature ``kappa`` and ``k'`` its
arc-length derivative.) The wheel speeds are ``theta'_R = (v + b_h w)/r = (sigma + b_h
k) s'/r`` and ``theta'_L = (sigma - b_h k) s'/r`` (``b_h`` the half track, ``r`` the wheel
radius), so ``|theta'| <= omega_max`` is the linear bound
``b <= (omega_max r / |sigma +- b_h k|)^2``; the lateral acceleration is
``v w = sigma k b`` and the speed ``sigma sqrt(b)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from wmr_opt.model.params import PARAMETER_NAMES, PlantBatch, b1_of, b2_of
from wmr_opt.trajectory import ArcLengthPath

_R = PARAMETER_NAMES.index("wheel_radius_m")
_B = PARAMETER_NAMES.index("half_track_m")


@dataclass(frozen=True)
class PathGeometry:
    """Speed and heading rate of a path per unit of its parameter, at some stations.

    Attributes
    ----------
    sigma, dsigma : numpy.ndarray
        ``|P'|`` [-] and its derivative [1/m].
    kappa, dkappa : numpy.ndarray
        Heading rate per unit parameter ``k = (P' x P'')/sigma^2`` [1/m] (positive to the
        left; the curvature for a unit-speed path) and its derivative [1/m^2].
    """

    sigma: np.ndarray
    dsigma: np.ndarray
    kappa: np.ndarray
    dkappa: np.ndarray

    @property
    def curvature_per_m(self) -> np.ndarray:
        """Curvature ``k / sigma`` [1/m]."""
        return self.kappa / self.sigma


def path_geometry(path: ArcLengthPath, s_m: np.ndarray) -> PathGeometry:
    """The :class:`PathGeometry` of ``path`` at stations ``s_m`` [m] (any shape)."""
    d = path.evaluate(s_m)
    p1, p2, p3 = d[1], d[2], d[3]
    sigma2 = p1[..., 0] ** 2 + p1[..., 1] ** 2
    sigma = np.sqrt(sigma2)
    dot12 = p1[..., 0] * p2[..., 0] + p1[..., 1] * p2[..., 1]
    cross12 = p1[..., 0] * p2[..., 1] - p1[..., 1] * p2[..., 0]
    cross13 = p1[..., 0] * p3[..., 1] - p1[..., 1] * p3[..., 0]
    return PathGeometry(sigma, dot12 / sigma, cross12 / sigma2,
                        cross13 / sigma2 - 2.0 * cross12 * dot12 / sigma2**2)


def path_speed_accel(geom: PathGeometry, accel: np.ndarray, speed2: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Robot speed ``v`` [m/s] and tangential acceleration ``dv/dt`` [m/s^2].

    ``accel`` is ``s''`` [m/s^2] and ``speed2`` is ``s'^2`` [m^2/s^2] (nonnegative).
    """
    speed = geom.sigma * np.sqrt(np.maximum(speed2, 0.0))
    return speed, geom.sigma * accel + geom.dsigma * speed2


def plant_gains(plants: PlantBatch) -> tuple[np.ndarray, np.ndarray]:
    """``beta1 = 1/b1`` [N m s^2/m] and ``beta2 = 1/b2`` [N m s^2/rad], one per plant."""
    p = plants.params.T
    return 1.0 / b1_of(*p), 1.0 / b2_of(*p)


def wheel_torques(geom: PathGeometry, accel: np.ndarray, speed2: np.ndarray,
                  plants: PlantBatch) -> np.ndarray:
    """Feed-forward wheel torques that make each plant follow the path exactly.

    Parameters
    ----------
    geom : PathGeometry
        The path at the stations, shape ``S``.
    accel : numpy.ndarray
        ``s''`` [m/s^2], shape ``S``.
    speed2 : numpy.ndarray
        ``s'^2`` [m^2/s^2], shape ``S``.
    plants : PlantBatch
        ``P`` plants (parameters and constant disturbances).

    Returns
    -------
    numpy.ndarray
        Shape ``(P, *S, 2)``: ``[tau_R, tau_L]`` [N m].
    """
    beta1, beta2 = plant_gains(plants)
    shape = (len(plants),) + (1,) * np.ndim(geom.kappa)
    beta1, beta2 = beta1.reshape(shape), beta2.reshape(shape)
    d1 = plants.disturbance_Nm[:, 0].reshape(shape)
    d2 = plants.disturbance_Nm[:, 1].reshape(shape)
    u1 = beta1 * (geom.sigma * accel + geom.dsigma * speed2) - d1
    u2 = beta2 * (geom.kappa * accel + geom.dkappa * speed2) - d2
    return np.stack([0.5 * (u1 + u2), 0.5 * (u1 - u2)], axis=-1)


def wheel_speed_factor(geom: PathGeometry, plants: PlantBatch) -> np.ndarray:
    """Largest ``|sigma +- b_h k| / r`` over the plants and both wheels [1/m].

    A wheel's speed is this factor times ``s'``, so ``s' <= omega_max / factor`` bounds
    every wheel of every plant.
    """
    r = plants.params[:, _R][:, None]
    bh = plants.params[:, _B][:, None]
    k = np.ravel(geom.kappa)[None, :]
    sig = np.ravel(geom.sigma)[None, :]
    factor = np.maximum(np.abs(sig + bh * k), np.abs(sig - bh * k)) / r
    return factor.max(axis=0).reshape(np.shape(geom.kappa))


@dataclass(frozen=True)
class TorqueRows:
    """The torque limits of a set of plants as rows ``lo <= c_a a + c_b b <= hi``.

    Attributes
    ----------
    beta : numpy.ndarray
        Shape ``(G, 2)``: the ``(beta1, beta2)`` pairs kept (the vertices of their convex
        hull when every plant has the same disturbance range; all distinct pairs otherwise).
    lo, hi : numpy.ndarray
        Shape ``(G, 2)``: bounds of the dynamic part of ``[tau_R, tau_L]`` [N m].
    """

    beta: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    def coefficients(self, geom: PathGeometry) -> tuple[np.ndarray, np.ndarray]:
        """``c_a`` [N m s^2/m] and ``c_b`` [N m s^2/m^2], each shape ``(G, 2, n)``."""
        b1 = self.beta[:, 0][:, None]
        b2 = self.beta[:, 1][:, None]
        lin_a, lin_b = b1 * geom.sigma, b1 * geom.dsigma
        yaw_a, yaw_b = b2 * geom.kappa, b2 * geom.dkappa
        ca = np.stack([0.5 * (lin_a + yaw_a), 0.5 * (lin_a - yaw_a)], axis=1)
        cb = np.stack([0.5 * (lin_b + yaw_b), 0.5 * (lin_b - yaw_b)], axis=1)
        return ca, cb


def torque_rows(plants: PlantBatch, limit_Nm: float) -> TorqueRows:
    """Reduce ``|tau_w| <= limit_Nm`` over every plant to few linear rows.

    The dynamic part of a torque is linear in ``(beta1, beta2)``; the offset
    ``o_R = -(d1 + d2)/2``, ``o_L = -(d1 - d2)/2`` is a constant. For plants sharing a gain
    pair the binding bounds are ``limit - max(o)`` and ``-limit - min(o)``; when every
    pair has the same offset range, the hull vertices of the pairs suffice.

    Parameters
    ----------
    plants : PlantBatch
        The plants (e.g. the 64 vertices of the uncertainty box).
    limit_Nm : float
        Usable torque per wheel [N m] (limit less the reserve).

    Returns
    -------
    TorqueRows
        ``lo <= 0 <= hi`` only if the limit covers the disturbance; callers check.
    """
    beta1, beta2 = plant_gains(plants)
    d = plants.disturbance_Nm
    offset = np.stack([-0.5 * (d[:, 0] + d[:, 1]), -0.5 * (d[:, 0] - d[:, 1])], axis=1)
    pairs, inverse = np.unique(np.round(np.stack([beta1, beta2], axis=1), 12), axis=0,
                               return_inverse=True)
    inverse = np.ravel(inverse)
    off_max = np.stack([offset[inverse == g].max(axis=0) for g in range(len(pairs))])
    off_min = np.stack([offset[inverse == g].min(axis=0) for g in range(len(pairs))])
    same = np.allclose(off_max, off_max[0]) and np.allclose(off_min, off_min[0])
    if same and len(pairs) >= 3:
        try:
            keep = np.sort(ConvexHull(pairs).vertices)
        except QhullError:  # collinear pairs: keep them all
            keep = np.arange(len(pairs))
        pairs, off_max, off_min = pairs[keep], off_max[keep], off_min[keep]
    return TorqueRows(pairs, -limit_Nm - off_min, limit_Nm - off_max)
