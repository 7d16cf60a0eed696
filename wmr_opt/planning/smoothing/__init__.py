"""Smoothing of the shortest polyline into a curvature-bounded path that stays in free space.

The paper's smoother is a cubic spline through the polyline's corners. Every corner
of a shortest path touches an obstacle, so such a spline usually cuts into one; it is
kept as the default and *verified*, and when it leaves the free space (or bends more
than the curvature bound) the path is *repaired*, locally first:

* each run of corners is rounded by a circle of radius slightly above
  ``1 / max_curvature`` whose disk *contains* the corners (the path goes round the
  outside of the obstacle corner instead of cutting it), the path being the chain of
  lines tangent to consecutive circles; the centres are placed by SLSQP to minimise
  the length (:func:`tangent_circle_path`). Only the corners that need room move the
  path, so it stays within a fraction of a percent of the polyline's length. The
  radius is raised in small steps until the fitted path passes the verification.

If that fails (another obstacle in the way of a shifted line, an S-bend too tight for
two circles), the older global repair runs:

1. the polyline is re-planned with obstacles and walls grown by a small extra margin
   ``delta`` (so every point of it is at least ``delta`` from the grown obstacles);
2. each corner of that polyline is rounded with a circular fillet whose deviation from
   the corner is at most ``delta`` -- so the fillet stays in the free space -- and whose
   radius is the largest that fits between neighbouring fillets;
3. an optional start heading is honoured with a lead-in arc;
4. the result is sampled at uniform arc length and fitted with the C4 quintic
   :class:`~wmr_opt.trajectory.ArcLengthPath`, which is verified again.

Verification samples the final path densely (``check_spacing_m``) and checks that the
sampled polyline is covered by the free space (GEOS) and the curvature bound; the
chord between samples departs from the curve by at most ``kappa h^2 / 8`` (5e-6 m at
2 mm and 10 1/m).

Modules: :mod:`.verify` (the verification), :mod:`.spline` (polylines and the cubic
spline), :mod:`.pieces` (lines and arcs, sampled into the quintic path), :mod:`.fillet`,
:mod:`.tangent_circles` (the two repairs) and :mod:`.smooth` (the driver).
"""

from wmr_opt.planning.smoothing.fillet import fillet_path
from wmr_opt.planning.smoothing.smooth import SmoothedPath, smooth
from wmr_opt.planning.smoothing.spline import clean_polyline, cubic_spline
from wmr_opt.planning.smoothing.tangent_circles import tangent_circle_path
from wmr_opt.planning.smoothing.verify import PathCheck, check_path, max_curvature

__all__ = [
    "PathCheck",
    "SmoothedPath",
    "check_path",
    "clean_polyline",
    "cubic_spline",
    "fillet_path",
    "max_curvature",
    "smooth",
    "tangent_circle_path",
]
