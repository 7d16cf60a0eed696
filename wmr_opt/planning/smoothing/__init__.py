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
  With a start heading the path begins with a lead-in turn on a circle tangent to it;
  the line after that turn leaves from off the polyline's first leg and may cut an
  obstacle vertex the polyline did not touch, so when no radius passes, the corners
  are re-planned from the end of the lead-in (iterated until they settle) and the
  radii are tried again (:func:`.tangent_circles.replanned_lead_in_path`).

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

Both repairs are curvature-continuous (G2): every line joins an arc through a clothoid
(Euler spiral, Fresnel integrals) whose ``|d kappa / ds|`` is bounded by
``max_curvature_rate_per_m2`` (default 100 1/m^2: a 0.1 m transition into the
tightest 0.1 m arc), and a turn too small for two full clothoids is two clothoids
meeting at a lower peak curvature. The tangent circles keep their disks (the lines are
tangent to slightly larger concentric circles), the fillets their deviation from the
corner. Only when no G2 re-plan meets the curvature bound are arc fillets (curvature
steps) tried too, and the check reports their rate. The paper's cubic spline is G2
already and is accepted as before.

Verification samples the final path densely (``check_spacing_m``) and checks that the
sampled polyline is covered by the free space (GEOS) and the curvature bound; the
chord between samples departs from the curve by at most ``kappa h^2 / 8`` (5e-6 m at
2 mm and 10 1/m). It also reports ``|d kappa / ds|`` and the largest jump of the
curvature between samples every ``check_spacing_m / 4``.

The chooser returns no candidate over a bound: collision-free, the curvature and rate
bounds, and at most ``TUNING.max_length_ratio`` (1.01) times the polyline's length
(with a start heading, plus the lead-in turn's length). Without one, the robot stops and
turns on the spot only at the corners no leg within the bounds rounds, the legs between
being smooth (``"stops"``, :mod:`.stops`; timed by
:class:`~wmr_opt.trajectory.StopsTrajectory`, rest, turn, rest).

When no smooth candidate is collision-free, the shortest polyline itself is the result
(``"polyline"``): a straight one as it is, one with corners driven with stops and turns
on the spot (:mod:`.stop_and_turn`). A query whose start is its goal is a path of
length 0 that holds the pose (:mod:`.hold`).

Speed without changing a result: the verification measures the clearance exactly on a
few samples and only where the distance's Lipschitz bound leaves the minimum open
(:mod:`.clearance`). The tangent chain is defined once for scalars
(:func:`.chain_length.settle`: the circle placement's objective and the built pieces
are both of it) and once for arrays (:func:`.chain_batch.chain_rows`), run in real
arithmetic for a finite difference's points in one batch (bit for bit the scalar
values, ``tests/planning/test_planning_smoothing_fast.py``) and in complex steps for
the exact gradient (:mod:`.chain_gradient`; its values agree with the scalar
definition to 1e-12 relative, ``tests/planning/test_planning_chain_forms.py``).

Speed that changes a result slightly, every check kept (issue 14): :func:`smooth` runs
BLAS on one thread (SLSQP's tiny LAPACK calls were up to 100x slower with a thread
pool on a busy machine; paths moved by up to 2.5e-8 m); the containment constraints
have their exact Jacobian; the proxy length is minimised to ``ftol`` 1e-8 in at most
60 iterations (it only starts the exact run, which keeps 1e-12); all placements of one
query share a work budget (:mod:`.budget`: 1500 objective evaluations, 8000 with a
start heading), after which the margin re-plans and at last the polyline take over;
the margin re-plans stop once 500 more are spent (verifications and fillets charged
per metre) and a collision-free candidate exists;
a candidate equal to one verified before, or no shorter than one within all bounds, is
not verified again; and a path that leaves the free space is not measured for
curvature. Every returned path is still verified by :func:`check_path`.

Modules: :mod:`.verify` (the verification), :mod:`.clearance` (its clearance),
:mod:`.spline` (polylines and the cubic spline), :mod:`.pieces` (lines, arcs and
clothoids, sampled into the quintic path), :mod:`.fillet`, :mod:`.tangent_circles` (the
two repairs), :mod:`.corners`, :mod:`.chain_length`, :mod:`.chain_batch` and
:mod:`.chain_gradient` (the circles' turns, lengths and gradient), :mod:`.budget` (the
optimiser's work cap), :mod:`.constants` (every tuning constant, with its unit and
reason), :mod:`.methods` (the typed methods), :mod:`.smooth` (the driver), :mod:`.stops`
(stops where needed), :mod:`.hold` and :mod:`.stop_and_turn` (the zero-length and
polyline references).
"""

from wmr_opt.planning.smoothing.constants import TUNING, Tuning
from wmr_opt.planning.smoothing.fillet import fillet_path
from wmr_opt.planning.smoothing.pieces import half_turn
from wmr_opt.planning.smoothing.smooth import SmoothedPath, polyline_fallback, smooth
from wmr_opt.planning.smoothing.spline import clean_polyline, cubic_spline
from wmr_opt.planning.smoothing.tangent_circles import tangent_circle_path
from wmr_opt.planning.smoothing.verify import (
    PathCheck,
    check_path,
    curvature_profile,
    max_curvature,
)

#: Default bound on ``|d kappa / ds|`` of a repaired path [1/m^2] (the public name of
#: ``TUNING.default_max_curvature_rate_per_m2``).
DEFAULT_MAX_CURVATURE_RATE_PER_M2 = TUNING.default_max_curvature_rate_per_m2

__all__ = [
    "DEFAULT_MAX_CURVATURE_RATE_PER_M2",
    "TUNING",
    "PathCheck",
    "SmoothedPath",
    "Tuning",
    "check_path",
    "clean_polyline",
    "cubic_spline",
    "curvature_profile",
    "fillet_path",
    "half_turn",
    "max_curvature",
    "polyline_fallback",
    "smooth",
    "tangent_circle_path",
]
