"""The smoothing's methods, typed: what :attr:`SmoothedPath.method` says.

:class:`Method` is a :class:`enum.StrEnum`: a method equals its string (``Method.CUBIC
== "cubic"``), prints and formats as it and is written to JSON as it, so reports and
callers comparing strings are unchanged. :class:`Strategy` is the interface of one
step of the chooser (:mod:`.smooth`): the driver runs the steps of its table in order
and returns the first result one gives.
"""

from __future__ import annotations

from enum import StrEnum
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:  # pragma: no cover
    from wmr_opt.planning.smoothing.smooth import SmoothedPath, _Query

__all__ = ["Method", "Strategy"]


class Method(StrEnum):
    """How a smoothed path was obtained."""

    #: The paper's cubic spline passed the verification.
    CUBIC = "cubic"
    #: Repaired locally by tangent circles (:mod:`.tangent_circles`).
    CIRCLES = "circles"
    #: Repaired by re-planning with a margin and filleting (:mod:`.fillet`).
    FILLET = "fillet"
    #: Smooth legs and turns on the spot at the corners no leg rounds (:mod:`.stops`).
    STOPS = "stops"
    #: The polyline itself, corners driven with stops (:mod:`.stop_and_turn`).
    POLYLINE = "polyline"
    #: A query whose start is its goal: the pose held (:mod:`.hold`).
    HOLD = "hold"


class Strategy(Protocol):
    """One step of the chooser: a way to find the smoothed path of a query."""

    @property
    def method(self) -> Method:
        """The method of the paths this step builds."""
        ...  # pragma: no cover

    def candidates(self, query: _Query) -> SmoothedPath | None:
        """Try this step on ``query``: the result to return, or ``None`` to go on.

        Parameters
        ----------
        query : _Query
            The query: its polyline, bounds and the candidates verified so far (which
            the step may add to).

        Returns
        -------
        SmoothedPath or None
            The path the chooser returns at once, or ``None`` (the next step runs).
        """
        ...  # pragma: no cover
