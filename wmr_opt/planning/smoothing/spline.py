"""Polylines for the smoother: cleaning, segment turns, and the paper's cubic spline."""

from __future__ import annotations

import numpy as np

from wmr_opt.trajectory import ArcLengthPath


def clean_polyline(points: np.ndarray) -> np.ndarray:
    """Drop consecutive duplicate points and exactly collinear interior points.

    Parameters
    ----------
    points : numpy.ndarray
        ``(k, 2)`` polyline [m].

    Returns
    -------
    numpy.ndarray
        ``(j, 2)`` polyline [m], ``j <= k``, with the same start and end.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    keep = np.ones(len(pts), dtype=bool)
    keep[1:] = np.any(pts[1:] != pts[:-1], axis=1)
    pts = pts[keep]
    if len(pts) < 3:
        return pts
    out = [pts[0]]
    for k in range(1, len(pts) - 1):
        u, w = pts[k] - out[-1], pts[k + 1] - pts[k]
        if u[0] * w[1] - u[1] * w[0] == 0.0 and u @ w > 0:
            continue
        out.append(pts[k])
    out.append(pts[-1])
    return np.array(out)


def polyline_turns(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Segment lengths, unit directions and signed turn at every vertex of a polyline.

    Parameters
    ----------
    pts : numpy.ndarray
        ``(k, 2)`` polyline [m] without repeated consecutive points.

    Returns
    -------
    seg_len, unit, turn
        ``(k - 1,)`` segment lengths [m], ``(k - 1, 2)`` unit directions, and ``(k,)``
        turns [rad] (counter-clockwise positive; 0 at the two ends).
    """
    seg = np.diff(pts, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    unit = seg / seg_len[:, None]
    turn = np.zeros(len(pts))
    cross = unit[:-1, 0] * unit[1:, 1] - unit[:-1, 1] * unit[1:, 0]
    turn[1:-1] = np.arctan2(cross, np.einsum("ij,ij->i", unit[:-1], unit[1:]))
    return seg_len, unit, turn


def cubic_spline(points: np.ndarray, start_heading_rad: float | None = None,
                 spacing_m: float = 0.005) -> ArcLengthPath:
    """The paper's cubic spline through the polyline's corners (arc-length parameterised).

    Parameters
    ----------
    points : numpy.ndarray
        ``(k, 2)`` polyline [m].
    start_heading_rad : float, optional
        Tangent direction at the start [rad]; free by default.
    spacing_m : float
        Arc-length spacing of the samples fitted by the quintic spline [m].

    Returns
    -------
    ArcLengthPath
        The spline; not verified (see :func:`~wmr_opt.planning.smoothing.check_path`).
    """
    return ArcLengthPath.through_waypoints(points, spacing_m, start_heading_rad)
