"""The smallest signed clearance of a path's samples, without measuring every sample.

:func:`~wmr_opt.planning.smoothing.check_path` needs ``min_i s_i d_i`` over thousands
of samples ``p_i``, ``d_i`` the distance to the free space's boundary and ``s_i = +1``
for a sample in the (closed) free space, ``-1`` outside. The distance is 1-Lipschitz,
``d_i >= d_j - |p_i - p_j|``, so it is measured exactly (the same nearest-edge query
and distance, :meth:`~wmr_opt.planning.geometry.FreeSpace.distance_to_boundary`) on
every ``stride``-th sample only, and then on the blocks of samples whose bound could
still beat the best value. The result is the very value the full computation returns
(that of the same sample); :func:`brute_force_min_signed_clearance` is the full one.
"""

from __future__ import annotations

import numpy as np

from wmr_opt.planning.geometry import FreeSpace

#: Samples per block; the first of each block is measured first.
DEFAULT_STRIDE = 16
#: Slack on the Lipschitz bound [m], far above the rounding of the distances.
_SLACK_M = 1e-9


def brute_force_min_signed_clearance(free: FreeSpace, points: np.ndarray,
                                     covered: np.ndarray) -> float:
    """``min_i s_i d_i`` measuring every sample (the reference).

    Parameters
    ----------
    free : FreeSpace
        The free space.
    points : numpy.ndarray
        ``(n, 2)`` samples [m], ``n >= 1``.
    covered : numpy.ndarray
        ``(n,)`` bool: the sample lies in the closed free space.

    Returns
    -------
    float
        The smallest signed distance [m] (negative: the deepest sample outside).
    """
    signed = free.distance_to_boundary(points) * np.where(covered, 1.0, -1.0)
    return float(np.min(signed))


def min_signed_clearance(free: FreeSpace, points: np.ndarray, covered: np.ndarray,
                         stride: int = DEFAULT_STRIDE) -> float:
    """``min_i s_i d_i``, equal to :func:`brute_force_min_signed_clearance`, pruned.

    With every sample in the free space it is the smallest distance; otherwise minus
    the largest distance of a sample outside (every signed value inside is >= 0).

    Parameters
    ----------
    free : FreeSpace
        The free space.
    points : numpy.ndarray
        ``(n, 2)`` samples [m], ``n >= 1``, consecutive ones close together (a path's).
    covered : numpy.ndarray
        ``(n,)`` bool: the sample lies in the closed free space.
    stride : int
        Samples per block.

    Returns
    -------
    float
        The smallest signed distance [m].
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    covered = np.asarray(covered, dtype=bool)
    if len(free.boundary_segments[0]) == 0 or len(pts) <= stride:
        return brute_force_min_signed_clearance(free, pts, covered)
    if np.all(covered):
        return _extreme_distance(free, pts, stride, largest=False)
    return -_extreme_distance(free, pts[~covered], stride, largest=True)


def _extreme_distance(free: FreeSpace, pts: np.ndarray, stride: int, largest: bool) -> float:
    """The smallest (``largest``: the largest) of the samples' distances [m], pruned."""
    n = len(pts)
    heads = np.arange(0, n, stride)
    block = np.arange(n) // stride
    reach = np.zeros(len(heads))  # farthest sample of each block from its head [m]
    np.maximum.at(reach, block, np.hypot(*(pts - pts[heads[block]]).T))
    d_head = free.distance_to_boundary(pts[heads])
    if largest:
        best = float(np.max(d_head))
        open_ = d_head + reach >= best - _SLACK_M
    else:
        best = float(np.min(d_head))
        open_ = d_head - reach <= best + _SLACK_M
    rest = np.nonzero(open_[block] & (np.arange(n) % stride != 0))[0]
    if len(rest) == 0:
        return best
    d_rest = free.distance_to_boundary(pts[rest])
    return max(best, float(np.max(d_rest))) if largest else min(best, float(np.min(d_rest)))
