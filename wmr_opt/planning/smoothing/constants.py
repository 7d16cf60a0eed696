"""The smoothing's tuning constants: one declared table, each with its unit and reason.

Every number the smoother was tuned with lives here, once: :class:`Tuning` declares
each as a field (:func:`constant`: value, unit, reason) and :data:`TUNING` is the one
instance the modules read (``TUNING.max_length_ratio``). :func:`table` lists them as
:class:`Constant` records, e.g. for docs or a report. A test checks that no module of
the package defines a tuning constant of its own.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

__all__ = ["TUNING", "Constant", "Tuning", "constant", "table"]


@dataclass(frozen=True)
class Constant:
    """One tuning constant: its name, value, unit and the reason for the value.

    Attributes
    ----------
    name : str
        The field of :class:`Tuning`.
    value : Any
        The value (a number or a tuple of numbers).
    unit : str
        Its unit (``"1"``: dimensionless).
    reason : str
        Why it has this value.
    """

    name: str
    value: Any
    unit: str
    reason: str


def constant(value: Any, unit: str, reason: str) -> Any:
    """A field of :class:`Tuning` with its unit and reason in the metadata.

    Parameters
    ----------
    value : Any
        The default (immutable: a number or a tuple).
    unit : str
        Its unit.
    reason : str
        Why it has this value (its whitespace, e.g. a wrapped line's, made single spaces).

    Returns
    -------
    dataclasses.Field
        The declared field.
    """
    return field(default=value, metadata={"unit": unit, "reason": " ".join(reason.split())})


@dataclass(frozen=True)
class Tuning:
    """The smoothing's tuning constants (see each field's reason, :func:`table`)."""

    # --- the chooser (smooth.py) ---
    max_length_ratio: float = constant(1.01, "1", """
        The smoothed path is at most this many times the shortest polyline's length: the
        smoothing may give up at most 1 % of the shortest path's optimality (what the
        planner's tests and benchmarks/bench_planner.py hold it to). The chooser enforces it:
        a longer candidate is never returned (with a start heading, none longer than this plus
        the lead-in turn's length); without one within every bound the robot stops and turns
        on the spot at the corners that need it (stops.py).""")
    radius_factor: float = constant(1.25, "1", """
        Fillet and lead-in radii are designed this much above 1 / max curvature, for the
        curvature overshoot of the quintic fit where an arc meets a line.""")
    circle_radius_factors: tuple[float, ...] = constant((1.01, 1.03, 1.06, 1.12, 1.25), "1", """
        Radii (times 1 / max curvature) tried by the tangent-circle repair, smallest first;
        the quintic fit overshoots the curvature where an arc meets a line, so the first is
        usually rejected by the verification and a slightly larger one passes.""")
    rate_factor: float = constant(1.3, "1", """
        Clothoids are designed at the rate bound over this factor: the quintic fit overshoots
        |d kappa / ds| by ~14 % where a clothoid meets a line or an arc and by ~25 % where two
        clothoids meet (measured).""")
    near_fraction: float = constant(0.1, "1", """
        A tangent-circle repair within this fraction of the allowed excess length is taken at
        once; a longer one is compared with the margin re-plans (the shortest wins).""")
    circle_budget_evaluations: float = constant(1500.0, "objective evaluations", """
        The tangent-circle repair's SLSQP runs may take this many (scalar equivalents,
        budget.py) in one query, over all radii and attachments: about the 94th percentile at
        500 obstacles and 0.2-0.4 s.""")
    heading_budget_evaluations: float = constant(8000.0, "objective evaluations", """
        circle_budget_evaluations with a start heading: both lead-in turns and the re-plans
        from the lead-in's end take many placements each.""")
    margin_budget_evaluations: float = constant(500.0, "objective evaluations", """
        The margin re-plans' own work (no more than the circles left of the query's): they
        stop at the next margin when it is spent and a collision-free candidate exists. It
        does not grow by what the circles did not spend: skipping the attached placements no
        angle can satisfy left ~1000 more to the re-plans of some queries, whose dozen fillets
        and verifications then took longer than the placements had.""")
    verify_evaluations_per_m: float = constant(3.0, "objective evaluations / m", """
        A verification charged to the work budget per metre of path (measured against one
        scalar evaluation of the circles' objective).""")
    fillet_evaluations_per_m: float = constant(1.5, "objective evaluations / m", """
        Building a fillet path charged per metre of path (measured likewise).""")
    # --- the circle placement (tangent_circles.py, chain_*.py, budget.py) ---
    slsqp_proxy: tuple[int, float] = constant((60, 1e-08), "(iterations, m)", """
        SLSQP (maxiter, ftol) of the proxy length: its optimum is only the exact run's
        starting point; at 1e-12 it ran to 200 iterations or a failed line search for no
        change of the result.""")
    slsqp_exact: tuple[int, float] = constant((200, 1e-12), "(iterations, m)", """
        SLSQP (maxiter, ftol) of the exact length: at 1e-10 it stopped centimetres short of
        the optimum on a few maps.""")
    restored_m2: float = constant(1e-13, "m^2", """
        _CircleLayout.restore moves containment constraints below -this to +this (a vertex
        ~4e-13 m inside its circle of radius ~0.12 m); a rounding's violation (~1e-18) is left
        alone.""")
    restore_step: float = constant(1e-06, "m or rad", """
        The largest change of a variable _CircleLayout.restore makes (a constraint nearly
        independent of the variables, e.g. of an attached circle's angle, is left).""")
    chain_iterations: int = constant(30, "iterations", """
        Fixed-point iterations of a chain's clothoid geometry (a chain not settled by then
        does not exist): the turns' geometry settles in a few.""")
    chain_settled_m: float = constant(1e-13, "m", """
        A chain's fixed-point iteration has converged when the corners' tangency distances and
        offsets change by at most this (summed per corner).""")
    gradient_settled: float = constant(1e-10, "m / variable unit", """
        The complex-step gradient's iteration also runs until the derivatives of the tangency
        distances and offsets settle to this (the implicit derivative).""")
    complex_step: float = constant(1e-20, "variable units", """
        The imaginary step of the complex-step gradient; its square underflows nothing that
        matters.""")
    failed_length_m: float = constant(1000000.0, "m", """
        The objective where a chain does not exist (far above any chain's length).""")
    stalled_evaluations: int = constant(10, "objective evaluations", """
        Objective evaluations in one SLSQP iteration from which its line search counts as
        exhausted (SLSQP backtracks up to 10 times after the full step).""")
    stalled_iterations: int = constant(3, "iterations", """
        Consecutive such iterations after which a run is stopped (budget.MeteredRun).""")
    # --- the pieces and fillets (pieces.py, fillet.py) ---
    default_max_curvature_rate_per_m2: float = constant(100.0, "1/m^2", """
        Default bound on |d kappa / ds| of a repaired path: at the default curvature bound of
        10 1/m a clothoid from a line to the tightest arc is 0.1 m long.""")
    deviation_use: float = constant(0.9, "1", """
        Fraction of the margin a fillet may use (the rest absorbs the spline fit's error).""")
    # --- the verification (verify.py, clearance.py) ---
    peak_fraction: float = constant(0.8, "1", """
        Sampled curvature maxima above this fraction of the largest are refined.""")
    least_stations: int = constant(16, "stations", """
        Least containment stations of a path (a short path is still sampled enough); the
        curvature stations are 4x the intervals (least_curvature_stations).""")
    clearance_stride: int = constant(64, "samples", """
        Samples per block of the clearance's first level; the first of each block is measured
        first.""")
    clearance_split: int = constant(4, "1", """
        Each level of the clearance splits the blocks left into this many.""")
    clearance_slack_m: float = constant(1e-09, "m", """
        Slack on the Lipschitz bound, far above the rounding of the distances.""")
    # --- stops (stops.py) ---
    min_turn_rad: float = constant(1e-09, "rad", """
        A turn at a join smaller than this is no stop (the legs join tangentially).""")
    trials_per_corner: int = constant(3, "legs", """
        Legs smoothed per corner of the polyline at most, over the whole split: the longest
        leg from each stop is tried first, so a split with few stops takes few trials; the cap
        bounds the work (a leg costs one smoothing query) when many corners need stops.""")

    @property
    def least_curvature_stations(self) -> int:
        """Least curvature stations of a path: 4x the intervals of :attr:`least_stations`."""
        return 4 * (self.least_stations - 1) + 1


#: The smoothing's tuning constants (the declared defaults).
TUNING = Tuning()


def table(tuning: Tuning = TUNING) -> tuple[Constant, ...]:
    """Every tuning constant as a record, in the order declared.

    Parameters
    ----------
    tuning : Tuning
        The constants (default :data:`TUNING`).

    Returns
    -------
    tuple of Constant
        Name, value, unit and reason of each.
    """
    return tuple(Constant(f.name, getattr(tuning, f.name), f.metadata["unit"],
                          f.metadata["reason"]) for f in dataclasses.fields(tuning))
