"""Verification of a smooth path: containment in the free space, clearance, curvature.

The curvature is also checked for continuity: ``|d kappa / ds|`` on the same dense
samples (:func:`curvature_profile`) and the largest jump of the signed curvature
between consecutive samples (a step in curvature shows as a jump the size of the
step; a continuous curvature as at most ``|d kappa / ds|`` times the spacing).

The final path is sampled densely (``check_spacing_m``) and the sampled polyline is
checked to be covered by the free space (GEOS); the chord between samples departs from
the curve by at most ``kappa h^2 / 8`` (5e-6 m at 2 mm and 10 1/m). The curvature is
sampled 4x more densely and refined at its peaks (:func:`max_curvature`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString

from wmr_opt.planning.geometry import FreeSpace
from wmr_opt.planning.smoothing.clearance import min_signed_clearance
from wmr_opt.planning.smoothing.constants import TUNING
from wmr_opt.trajectory import ArcLengthPath


@dataclass(frozen=True)
class PathCheck:
    """Verification of a smoothed path against the free space.

    Attributes
    ----------
    collision_free : bool
        The densely sampled path lies in the closed free space.
    min_clearance_m : float
        Smallest distance of a sample to the grown obstacles or walls [m]; negative
        (minus the deepest sample's distance) when the path leaves the free space.
    max_curvature_per_m : float
        Largest |curvature| over the samples [1/m].
    length_m : float
        Arc length [m].
    max_curvature_rate_per_m2 : float
        Largest ``|d kappa / ds|`` over the samples [1/m^2].
    max_curvature_jump_per_m : float
        Largest change of the signed curvature between consecutive samples (every
        ``check_spacing_m / 4``) [1/m].
    """

    collision_free: bool
    min_clearance_m: float
    max_curvature_per_m: float
    length_m: float
    max_curvature_rate_per_m2: float = 0.0
    max_curvature_jump_per_m: float = 0.0

    def as_dict(self) -> dict[str, float | bool]:
        """The check's fields by name (for JSON output)."""
        return {"collision_free": self.collision_free,
                "min_clearance_m": self.min_clearance_m,
                "max_curvature_per_m": self.max_curvature_per_m,
                "max_curvature_rate_per_m2": self.max_curvature_rate_per_m2,
                "max_curvature_jump_per_m": self.max_curvature_jump_per_m,
                "length_m": self.length_m}


def _derivatives(path: ArcLengthPath, s: np.ndarray, orders: tuple[int, ...]
                 ) -> list[np.ndarray]:
    """``path.evaluate(s)[k]`` for ``k`` in ``orders``, evaluating only those derivatives.

    :meth:`ArcLengthPath.evaluate` evaluates all five derivative splines; the checks
    need two or three of them on tens of thousands of stations (and on single ones
    in the peak search). The values are the same (the same splines at the same
    clipped stations); a path without the splines falls back to ``evaluate``.
    """
    splines = getattr(path, "_derivs", None)
    if splines is None:
        d = path.evaluate(s)
        return [d[k] for k in orders]
    t = np.clip(np.asarray(s, dtype=float), 0.0, path.length_m)
    return [splines[k](t) for k in orders]


def _curvature(path: ArcLengthPath, s: np.ndarray) -> np.ndarray:
    d1, d2 = _derivatives(path, s, (1, 2))
    speed = np.hypot(d1[..., 0], d1[..., 1])
    return np.abs(d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]) \
        / np.maximum(speed, 1e-12) ** 3


def curvature_profile(path: ArcLengthPath, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed curvature and its arc-length derivative at stations ``s``.

    Parameters
    ----------
    path : ArcLengthPath
        The path.
    s : numpy.ndarray
        Arc lengths [m].

    Returns
    -------
    kappa, rate
        Signed curvature [1/m] and ``d kappa / ds`` [1/m^2] (exact for the spline's
        own parameter, which is arc length to sampling accuracy).
    """
    v, a, j = _derivatives(path, s, (1, 2, 3))
    speed = np.maximum(np.hypot(v[..., 0], v[..., 1]), 1e-12)
    num = v[..., 0] * a[..., 1] - v[..., 1] * a[..., 0]
    num_rate = v[..., 0] * j[..., 1] - v[..., 1] * j[..., 0]
    den = speed ** 3
    den_rate = 3.0 * speed * (v[..., 0] * a[..., 0] + v[..., 1] * a[..., 1])
    kappa = num / den
    # d kappa / du divided by |dP/du| gives d kappa / ds
    return kappa, (num_rate * den - num * den_rate) / den ** 2 / speed


def _stations(length_m: float, spacing_m: float, least: int = TUNING.least_stations) -> np.ndarray:
    """Stations from 0 to ``length_m`` about ``spacing_m`` apart, at least ``least`` [m]."""
    return np.linspace(0.0, length_m, max(least, int(math.ceil(length_m / spacing_m)) + 1))


def max_curvature(path: ArcLengthPath, spacing_m: float = 0.0005, refine: int = 32,
                  stop_above: float = math.inf, sampled: np.ndarray | None = None) -> float:
    """Largest |curvature| of a path [1/m], sampled and refined at the peaks.

    The curvature is sampled every ``spacing_m`` (at least 61 stations); around the
    ``refine`` highest local maxima of the samples the peak is located by a bounded
    scalar search (to 1e-8 m), so a narrow curvature bump between samples is not
    missed. Only maxima above ``0.8`` of the sampled maximum are refined: the bumps of
    the quintic fit are a few millimetres wide, so sampling them every 0.5 mm
    underestimates them by a few percent at most (measured: 10.484 sampled vs 10.499 1/m refined).

    Parameters
    ----------
    path : ArcLengthPath
        The path.
    spacing_m : float
        Sampling step [m].
    refine : int
        Number of sampled local maxima refined.
    stop_above : float
        Return as soon as a curvature above this is found [1/m] (the samples' maximum
        or a refined peak; the result is then above it too, see
        :func:`exceeds_curvature`).
    sampled : numpy.ndarray, optional
        The |curvature| at the stations every ``spacing_m`` [1/m], already computed
        (:func:`check_path` has them from the curvature profile); the same result.

    Returns
    -------
    float
        The largest |curvature| found [1/m].
    """
    from scipy.optimize import minimize_scalar

    s = _stations(path.length_m, spacing_m, TUNING.least_curvature_stations)
    curv = _curvature(path, s) if sampled is None else sampled
    best = float(np.max(curv))
    if best > stop_above:
        return best
    peaks = np.nonzero((curv[1:-1] >= curv[:-2]) & (curv[1:-1] >= curv[2:])
                       & (curv[1:-1] >= TUNING.peak_fraction * best))[0] + 1
    peaks = peaks[np.argsort(curv[peaks])[::-1][:refine]]
    for i in peaks:
        res = minimize_scalar(lambda x: -float(_curvature(path, np.array([x]))[0]),
                              bounds=(s[i - 1], s[i + 1]), method="bounded",
                              options={"xatol": 1e-8})
        best = max(best, -float(res.fun))
        if best > stop_above:
            break
    return best


def exceeds_curvature(path: ArcLengthPath, bound_per_m: float, spacing_m: float = 0.0005,
                      refine: int = 32) -> bool:
    """Whether ``max_curvature(path, spacing_m, refine) > bound_per_m``, deciding early.

    The maximum only grows as the peaks are refined, so once the samples' maximum
    or a refined peak is above the bound, so is the result: the remaining peaks
    (each a bounded scalar search) are not refined. The answer is the same as the
    full computation's.

    Parameters
    ----------
    path : ArcLengthPath
        The path.
    bound_per_m : float
        Curvature bound [1/m].
    spacing_m : float
        Sampling step [m] (as :func:`max_curvature`).
    refine : int
        Number of sampled local maxima refined (as :func:`max_curvature`).

    Returns
    -------
    bool
        The path's largest |curvature| exceeds the bound.
    """
    return max_curvature(path, spacing_m, refine, stop_above=bound_per_m) > bound_per_m


def _containment_samples(path: ArcLengthPath, free: FreeSpace, check_spacing_m: float
                         ) -> tuple[np.ndarray, bool]:
    """The path's containment samples [m] and whether the free space covers their polyline.

    A :class:`~wmr_opt.trajectory.JoinedPath` is also sampled at its joins (a stop
    at an obstacle's corner: a chord across the join would cut the corner).
    """
    stations = _stations(path.length_m, check_spacing_m)
    joins = getattr(path, "offsets_m", None)
    if joins is not None:
        stations = np.union1d(stations, joins)
    pts = _derivatives(path, stations, (0,))[0]
    region = free.region  # computed and prepared once per free space
    shapely.prepare(region)
    line = LineString(pts) if path.length_m > 0 else shapely.points(pts[0])
    return pts, bool(region.covers(line))


def leaves_free_space(path: ArcLengthPath, free: FreeSpace,
                      check_spacing_m: float = 0.002) -> bool:
    """Whether :func:`check_path` finds the path not collision free, deciding nothing else.

    The same samples and the same GEOS predicate as :func:`check_path`'s
    ``collision_free`` (its negation), without the clearance and the curvature: a
    candidate that collides is rejected for that alone (a few ms on a 30 m path
    instead of tens).

    Parameters
    ----------
    path : ArcLengthPath
        The path.
    free : FreeSpace
        The free space it must stay in.
    check_spacing_m : float
        Arc-length step of the containment samples [m] (as :func:`check_path`).

    Returns
    -------
    bool
        The sampled path leaves the closed free space.
    """
    return not _containment_samples(path, free, check_spacing_m)[1]


def check_path(path: ArcLengthPath, free: FreeSpace, check_spacing_m: float = 0.002,
               curvature_outside: bool = True) -> PathCheck:
    """Verify a smooth path: containment in the free space, clearance and curvature.

    Containment and clearance are checked on samples every ``check_spacing_m``; the
    curvature on samples 4x denser, refined at its peaks (:func:`max_curvature`).

    Parameters
    ----------
    path : ArcLengthPath
        The path to verify.
    free : FreeSpace
        The free space it must stay in.
    check_spacing_m : float
        Arc-length step of the containment samples [m].
    curvature_outside : bool
        Also measure the curvature of a path that leaves the free space; with
        ``False`` (a candidate that is rejected anyway) its curvature, rate and jump
        are NaN.

    Returns
    -------
    PathCheck
        Containment, clearance [m], largest |curvature| [1/m], length [m], largest
        ``|d kappa / ds|`` [1/m^2] and curvature jump [1/m].
    """
    pts, inside = _containment_samples(path, free, check_spacing_m)
    # the polyline through the samples is covered, so is every sample; otherwise a
    # point intersects the region exactly when the region covers it (closed set)
    covered = np.ones(len(pts), dtype=bool) if inside \
        else shapely.intersects_xy(free.region, pts[:, 0], pts[:, 1])
    # signed: negative for samples outside the free space (depth of the violation)
    clearance = min_signed_clearance(free, pts, covered)
    if not inside:
        clearance = min(clearance, 0.0)
        if not curvature_outside:
            return PathCheck(False, clearance, math.nan, float(path.length_m), math.nan,
                             math.nan)
    # the curvature's samples (every check_spacing_m / 4) serve its maximum, rate and jump
    fine_spacing = check_spacing_m / 4
    signed, rate = curvature_profile(path, _stations(path.length_m, fine_spacing,
                                                     TUNING.least_curvature_stations))
    kappa = max_curvature(path, fine_spacing, sampled=np.abs(signed))
    return PathCheck(inside, clearance, kappa, float(path.length_m),
                     float(np.max(np.abs(rate))), float(np.max(np.abs(np.diff(signed)))))

