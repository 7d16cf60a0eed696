"""A cap on the optimiser's work in one smoothing query, in objective evaluations.

The tangent-circle repair runs SLSQP for each radius, attachment and lead-in it tries;
on a crowded map some placements run many iterations each, and a line search on the
exact length may evaluate it a dozen times per iteration. A :class:`WorkBudget` shared
by all of them bounds the total deterministically (the same query does the same work
on any machine and load): :class:`MeteredRun` charges every evaluation of a run to it,
one unit per scalar evaluation and :func:`batch_cost` per batched finite-difference
gradient (about what they take in time), and stops the run at its next iteration once
the budget is spent (SLSQP's callback raises :class:`StopIteration`; the run returns
its last iterate). No placement starts on a spent budget. With the exact gradient
of :mod:`~wmr_opt.planning.smoothing.chain_gradient` a run is also stopped when its
line search is exhausted three iterations in a row (a non-smooth objective). Whatever centres a run
ends with are verified like any other; when the repair finds nothing in its budget,
the margin re-plans (no SLSQP) and at last the polyline fallback take over.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from wmr_opt.planning.smoothing.constants import TUNING


def batch_cost(points: int) -> float:
    """Cost of one batched evaluation of ``points`` objective values, in scalar evaluations.

    Measured: a batch of 21 points takes about 4 scalar evaluations' time (numpy's
    fixed cost per array operation dominates).
    """
    return 2.0 + points / 8.0


@dataclass
class WorkBudget:
    """Objective evaluations left for the optimiser in one smoothing query.

    Attributes
    ----------
    evaluations : float
        Scalar-evaluation equivalents left.
    spent : float
        Used so far.
    """

    evaluations: float
    spent: float = 0.0

    @property
    def exhausted(self) -> bool:
        """Nothing is left."""
        return self.evaluations <= 0

    def spend(self, evaluations: float) -> None:
        """Take ``evaluations`` (scalar-evaluation equivalents) off the budget."""
        self.evaluations -= evaluations
        self.spent += evaluations


class MeteredRun:
    """The objective, the gradient's batch map and the callback of one SLSQP run.

    Parameters
    ----------
    fun : callable
        ``fun(x, *args)``: the objective [m].
    workers : callable
        The batch map scipy evaluates finite-difference points with
        (``workers(func, points)``).
    budget : WorkBudget or None
        Charged for every evaluation; ``None``: nothing is charged or stopped.
    gradient : callable, optional
        ``gradient(x, *args) -> (grad, cost)``: the objective's gradient [m per
        variable unit] and its cost in scalar evaluations (:meth:`jac`).

    Notes
    -----
    With an exact gradient a line search that backtracks to its limit means the
    objective is not smooth along the step (a lead turn's sweep wrapping round by a
    full turn, a chain ceasing to exist); SLSQP then crawls at ~11 evaluations per
    iteration to its iteration limit. The run is stopped (as by a spent budget) after
    ``TUNING.stalled_iterations`` consecutive iterations of at least
    ``TUNING.stalled_evaluations`` objective evaluations each.
    """

    def __init__(self, fun: Callable[..., float],
                 workers: Callable[[Callable, Iterable], list], budget: WorkBudget | None,
                 gradient: Callable[..., tuple[Any, float]] | None = None) -> None:
        self._fun = fun
        self._workers = workers
        self._gradient = gradient
        self.budget = budget
        self._evaluations = 0  # objective evaluations since the last iteration
        self._stalled = 0  # consecutive iterations with an exhausted line search
        self.best: tuple[float, Any] | None = None  # the lowest objective evaluated, at x


    def fun(self, x: Any, *args: Any) -> float:
        """The objective at ``x``, charged one evaluation [m]."""
        if self.budget is not None:
            self.budget.spend(1.0)
        self._evaluations += 1
        value = self._fun(x, *args)
        if self.best is None or value < self.best[0]:
            self.best = (value, x.copy() if hasattr(x, "copy") else x)
        return value

    def jac(self, x: Any, *args: Any) -> Any:
        """The gradient at ``x`` by ``gradient``, charged the cost it reports.

        ``gradient(x, *args)`` returns the gradient and its cost in scalar evaluations.
        """
        if self._gradient is None:
            raise ValueError("MeteredRun.jac: no gradient was given to this run")
        grad, cost = self._gradient(x, *args)
        if self.budget is not None:
            self.budget.spend(cost)
        return grad

    def workers(self, func: Callable, points: Iterable) -> list:
        """The batch map, charged :func:`batch_cost` of the points."""
        pts = list(points)
        if self.budget is not None:
            self.budget.spend(batch_cost(len(pts)))
        return self._workers(func, pts)

    def callback(self, xk: Any) -> None:
        """Stop the run (:class:`StopIteration`) once the budget is spent or it stalls.

        Stalling is counted only with a ``gradient`` (see the class notes).
        """
        del xk
        if self.budget is not None and self.budget.exhausted:
            raise StopIteration
        stalled = self._gradient is not None and self._evaluations >= TUNING.stalled_evaluations
        self._stalled = self._stalled + 1 if stalled else 0
        self._evaluations = 0
        if self._stalled >= TUNING.stalled_iterations:
            raise StopIteration
