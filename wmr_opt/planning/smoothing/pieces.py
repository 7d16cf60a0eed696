"""Line and arc pieces of a repaired path, and their sampling into a quintic path.

Both repairs (:mod:`~wmr_opt.planning.smoothing.fillet` and
:mod:`~wmr_opt.planning.smoothing.tangent_circles`) build a chain of :class:`Piece`
objects; :func:`pieces_path` samples it at uniform arc length and fits the C4 quintic
:class:`~wmr_opt.trajectory.ArcLengthPath` through the samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wmr_opt.trajectory import ArcLengthPath


def left_normal(v: np.ndarray) -> np.ndarray:
    """``v`` turned 90 degrees counter-clockwise.

    Parameters
    ----------
    v : numpy.ndarray
        ``(2,)`` vector.

    Returns
    -------
    numpy.ndarray
        ``(2,)`` vector ``(-v_y, v_x)``, of the same length.
    """
    return np.array([-v[1], v[0]])


@dataclass(frozen=True)
class Piece:
    """A line (curvature 0) or circular arc of a repaired path.

    Attributes
    ----------
    start : numpy.ndarray
        ``(2,)`` start point [m].
    direction : numpy.ndarray
        ``(2,)`` unit tangent at the start.
    length : float
        Arc length [m].
    signed_curvature : float
        Curvature [1/m], positive turning counter-clockwise; 0 for a line.
    """

    start: np.ndarray
    direction: np.ndarray  # unit tangent at start
    length: float
    signed_curvature: float

    def at(self, s: np.ndarray) -> np.ndarray:
        """Points at arc lengths ``s`` [m] from the start, ``(n, 2)`` [m]."""
        if self.signed_curvature == 0.0:
            return self.start + s[:, None] * self.direction
        k = self.signed_curvature
        ang = k * s
        left = left_normal(self.direction)
        return (self.start + (np.sin(ang) / k)[:, None] * self.direction
                + ((1.0 - np.cos(ang)) / k)[:, None] * left)


def _end_direction(piece: Piece) -> np.ndarray:
    ang = piece.signed_curvature * piece.length
    c, s = math.cos(ang), math.sin(ang)
    d = piece.direction
    return np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])


def pieces_path(pieces: list[Piece], goal: np.ndarray, spacing_m: float) -> ArcLengthPath:
    """Sample lines and arcs at uniform arc length and fit the quintic path.

    Parameters
    ----------
    pieces : list of Piece
        Consecutive pieces (pieces of zero length are skipped).
    goal : numpy.ndarray
        ``(2,)`` end point [m]; the last sample is set to it exactly.
    spacing_m : float
        Largest arc-length spacing of the samples [m] (at least 8 samples).

    Returns
    -------
    ArcLengthPath
        The quintic fit, with the first and last pieces' tangent and curvature vector
        as end derivatives.
    """
    pieces = [p for p in pieces if p.length > 0.0] or pieces[:1]
    lengths = np.array([p.length for p in pieces])
    total = float(lengths.sum())
    n = max(8, int(math.ceil(total / spacing_m)) + 1)
    s = np.linspace(0.0, total, n)
    edges = np.concatenate([[0.0], np.cumsum(lengths)])
    which = np.clip(np.searchsorted(edges, s, side="right") - 1, 0, len(pieces) - 1)
    out = np.empty((n, 2))
    for j, piece in enumerate(pieces):
        sel = which == j
        if np.any(sel):
            out[sel] = piece.at(np.clip(s[sel] - edges[j], 0.0, piece.length))
    out[-1] = goal  # end exactly at the goal
    first, last = pieces[0], pieces[-1]
    ends = (first.direction, first.signed_curvature * left_normal(first.direction),
            _end_direction(last), last.signed_curvature * left_normal(_end_direction(last)))
    return ArcLengthPath(s, out, end_derivatives=ends)
