"""A cap on the optimiser's work in one smoothing query, counted in objective evaluations.

The tangent-circle repair runs SLSQP for each radius, attachment and lead-in it tries;
on a crowded map some placements run many iterations each. A :class:`WorkBudget`
shared by all of them bounds the total deterministically (the same query does the
same work on any machine and load): each SLSQP run is given at most the iterations
the evaluations left pay for, and none starts once the budget is spent. A run cut
short still returns its best feasible centres, which are verified like any other;
when the repair finds nothing in its budget the margin re-plans (no SLSQP) and at
last the polyline fallback take over.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class WorkBudget:
    """Objective evaluations left for the optimiser in one smoothing query.

    Attributes
    ----------
    evaluations : int
        Evaluations left (an SLSQP iteration on ``n`` variables costs about ``n + 1``:
        the point and its forward-difference gradient).
    spent : int
        Evaluations used so far.
    """

    evaluations: int
    spent: int = 0

    @property
    def exhausted(self) -> bool:
        """No evaluation is left."""
        return self.evaluations <= 0

    def iterations(self, wanted: int, variables: int) -> int:
        """The SLSQP iteration limit the evaluations left pay for (at most ``wanted``).

        Parameters
        ----------
        wanted : int
            The run's own iteration limit.
        variables : int
            Number of variables.

        Returns
        -------
        int
            ``min(wanted, evaluations // (variables + 2))``; 0 when spent.
        """
        return max(0, min(wanted, self.evaluations // (variables + 2)))

    def spend(self, evaluations: int) -> None:
        """Take ``evaluations`` (an SLSQP result's ``nfev``) off the budget."""
        self.evaluations -= evaluations
        self.spent += evaluations
