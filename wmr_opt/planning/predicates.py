"""Exact geometric predicates on float coordinates.

The orientation test follows Shewchuk's adaptive scheme: the float determinant is
trusted when its magnitude exceeds a proven forward error bound, and the few
uncertain cases are decided exactly with rational arithmetic. No tolerance is
involved: the sign returned is the sign of the exact determinant of the given
double-precision coordinates.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np

#: Shewchuk's ``ccwerrboundA`` = (3 + 16 eps) eps, eps = 2**-53.
_CCW_ERRBOUND_A = (3.0 + 16.0 * 2.0**-53) * 2.0**-53
#: Below this bound, products may have underflowed: decide exactly.
_TINY = 1e-280


def _exact_orient(ax: float, ay: float, bx: float, by: float, cx: float, cy: float) -> int:
    fax, fay, fbx, fby, fcx, fcy = (Fraction(v) for v in (ax, ay, bx, by, cx, cy))
    det = (fax - fcx) * (fby - fcy) - (fay - fcy) * (fbx - fcx)
    return (det > 0) - (det < 0)


def orient(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray,
           cx: np.ndarray, cy: np.ndarray) -> np.ndarray:
    """Sign of the orientation of the triangles ``(a, b, c)``, element-wise and exact.

    Parameters
    ----------
    ax, ay, bx, by, cx, cy : array_like
        Coordinates [m] of the three points, broadcastable to one shape.

    Returns
    -------
    numpy.ndarray of int8
        +1 where ``c`` lies left of the directed line ``a -> b`` (counter-clockwise),
        -1 where it lies right, 0 where the three points are exactly collinear.
    """
    if np.ndim(ax) == 0 and all(np.ndim(v) == 0 for v in (ay, bx, by, cx, cy)):
        return orient(*(np.atleast_1d(np.asarray(v, dtype=float))
                        for v in (ax, ay, bx, by, cx, cy)))[0]
    detleft = (ax - cx) * (by - cy)
    detright = (ay - cy) * (bx - cx)
    det = detleft - detright
    bound = _CCW_ERRBOUND_A * (np.abs(detleft) + np.abs(detright))
    sign = np.sign(det).astype(np.int8)
    # A product is certainly 0 when one factor is (float differences are exactly 0 only
    # for equal operands); tiny bounds, where underflow voids the error analysis, go
    # to the exact path as well.
    zero_left = ((ax - cx) == 0) | ((by - cy) == 0)
    zero_right = ((ay - cy) == 0) | ((bx - cx) == 0)
    unsure = (((np.abs(det) <= bound) | (bound < _TINY)) & ~(zero_left & zero_right))
    if np.any(unsure):
        ax, ay, bx, by, cx, cy = np.broadcast_arrays(*(np.asarray(v, dtype=float)
                                                       for v in (ax, ay, bx, by, cx, cy)))
        idx = np.nonzero(unsure)
        vals = [_exact_orient(*args) for args in zip(ax[idx], ay[idx], bx[idx], by[idx],
                                                      cx[idx], cy[idx], strict=True)]
        sign[idx] = np.asarray(vals, dtype=np.int8)
    return sign


def orient_points(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """:func:`orient` for point arrays of shape ``(..., 2)``."""
    return orient(a[..., 0], a[..., 1], b[..., 0], b[..., 1], c[..., 0], c[..., 1])


def in_closed_wedge(apex: np.ndarray, prev: np.ndarray, nxt: np.ndarray,
                    target: np.ndarray) -> np.ndarray:
    """Whether ``target`` lies in the closed free wedge at a boundary vertex.

    The boundary of the free region passes ``prev -> apex -> nxt`` with the free region
    on its left, so the free wedge at ``apex`` is swept counter-clockwise from the
    direction of ``nxt`` to the direction of ``prev``.

    Parameters
    ----------
    apex, prev, nxt, target : numpy.ndarray
        Points, shape ``(..., 2)`` [m], broadcastable.

    Returns
    -------
    numpy.ndarray of bool
        True where the direction ``target - apex`` is inside the wedge or on its rays.
    """
    turn = orient_points(prev, apex, nxt)
    s_next = orient_points(apex, nxt, target)  # cross(nxt - apex, target - apex)
    s_prev = orient_points(apex, target, prev)  # cross(target - apex, prev - apex)
    convex = (s_next >= 0) & (s_prev >= 0)
    # Reflex: outside the open complement wedge swept from prev to nxt.
    comp = (orient_points(apex, prev, target) > 0) & (orient_points(apex, target, nxt) > 0)
    flat = s_next >= 0
    return np.where(turn > 0, convex, np.where(turn < 0, ~comp, flat))
