"""The smallest signed clearance of a path's samples, without measuring every sample.

:func:`~wmr_opt.planning.smoothing.check_path` needs ``min_i s_i d_i`` over thousands
of samples ``p_i``, ``d_i`` the distance to the free space's boundary and ``s_i = +1``
for a sample in the (closed) free space, ``-1`` outside. The distance is 1-Lipschitz,
``d_i >= d_j - |p_i - p_j|``, so it is measured exactly (the same nearest-edge query
and distance, :meth:`~wmr_opt.planning.geometry.FreeSpace.distance_to_boundary`) on
every ``stride``-th sample only, and then on the blocks of samples whose bound could
still beat the best value, split in quarters level by level (on a 33 m path hugging
obstacles: 1214 samples measured of 16 405, against 2316 with one level of 16). The
result is the very value the full computation returns (that of the same sample);
:func:`brute_force_min_signed_clearance` is the full one.
"""

from __future__ import annotations

import numpy as np

from wmr_opt.planning.geometry import FreeSpace
from wmr_opt.planning.smoothing.constants import TUNING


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
                         stride: int = TUNING.clearance_stride) -> float:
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
        Samples per block of the first level (then a quarter per level).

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


def _levels(stride: int) -> list[int]:
    """Block sizes from ``stride`` down to 1, a quarter each level (``64 -> 64, 16, 4, 1``)."""
    sizes = [max(1, int(stride))]
    while sizes[-1] > 1:
        sizes.append(max(1, sizes[-1] // TUNING.clearance_split))
    return sizes


def _extreme_distance(free: FreeSpace, pts: np.ndarray, stride: int, largest: bool) -> float:
    """The smallest (``largest``: the largest) of the samples' distances [m], pruned.

    The first sample of every block of ``stride`` is measured; a block whose bound
    (its first sample's value less its farthest sample's distance from it) cannot beat
    the best value so far is dropped, the others are split in quarters whose first
    samples are measured, and so on down to single samples. Every sample not measured
    is provably worse than the best by more than ``TUNING.clearance_slack_m``.
    """
    n = len(pts)
    sign = -1.0 if largest else 1.0  # the largest distance is the smallest of -d
    sizes = _levels(stride)
    starts = np.arange(0, n, sizes[0])
    values = sign * free.distance_to_boundary(pts[starts])
    best = float(np.min(values))
    for size, sub in zip(sizes[:-1], sizes[1:], strict=True):
        members = starts[:, None] + np.arange(size)[None, :]
        members = np.where(members < n, members, starts[:, None])  # a short last block
        reach = np.max(np.hypot(*np.moveaxis(pts[members] - pts[starts][:, None, :], 2, 0)),
                       axis=1)  # farthest sample of each block from its first [m]
        keep = values - reach <= best + TUNING.clearance_slack_m
        starts, values = starts[keep], values[keep]
        heads = (starts[:, None] + np.arange(sub, size, sub)[None, :]).ravel()
        heads = heads[heads < n]
        if len(heads) == 0:
            continue
        measured = sign * free.distance_to_boundary(pts[heads])
        best = min(best, float(np.min(measured)))
        order = np.argsort(np.concatenate([starts, heads]), kind="stable")
        starts = np.concatenate([starts, heads])[order]
        values = np.concatenate([values, measured])[order]
    return sign * best
