"""Worst vertex and the stability borders: largest latency, smallest layer, largest gains.

Each border is the value where the loop stops meeting a required gain margin (2 by
default; 1 is the stability border) at the worst corner of the uncertainty box. The search
is worst-vertex-first: scan and bisect the parameter on the current worst corner, check
every corner at the result, and repeat with any corner that fails there. It assumes the
margin is monotone in the parameter near the border (the scan brackets the first crossing).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from wmr_opt.analysis.linearize import LinearLoop
from wmr_opt.analysis.margins import gain_margins, meets_gain_margin
from wmr_opt.analysis.motion import LoopTiming
from wmr_opt.analysis.problem import LoopProblem, vertex_plants
from wmr_opt.errors import ConfigError

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class VertexRank:
    """A corner of the box and how close its loop is to instability.

    Attributes
    ----------
    index : int
        Row of ``UncertaintyBox.vertices``.
    min_gain_margin : float
        The smallest upper gain margin over the loops u1, u2, both (0: unstable).
    spectral_radius : float
        Largest closed-loop pole modulus.
    """

    index: int
    min_gain_margin: float
    spectral_radius: float


@lru_cache(maxsize=4096)
def _cached_loop(problem: LoopProblem, index: int) -> LinearLoop:
    plants = vertex_plants(problem)
    return problem.linearize(plants.params[index], plants.disturbance_Nm[index])


def loop_at(problem: LoopProblem, index: int) -> LinearLoop:
    """The linearised loop at corner ``index`` (without prediction, one per timing-free key)."""
    if problem.timing.uses_predictor:
        return _cached_loop(problem, index)
    key = dataclasses.replace(problem, timing=LoopTiming(1.0))  # the law ignores the timing
    return dataclasses.replace(_cached_loop(key, index), timing=problem.timing)


def rank_vertices(problem: LoopProblem) -> list[VertexRank]:
    """Every corner, worst first (smallest gain margin, then largest spectral radius).

    Returns
    -------
    list of VertexRank
        One per corner of the box.
    """
    from wmr_opt.analysis.discrete import delayed_plant, law_gain
    from wmr_opt.analysis.margins import _channel_loop, _radius

    ranks = []
    for i in range(len(vertex_plants(problem))):
        loop = loop_at(problem, i)
        if loop.timing.multirate:
            from wmr_opt.analysis import multirate

            tick = loop.timing.law_period_s
            gm = min(multirate.gain_margin(loop, loop.B_nominal, tick, ch)
                     for ch in (0, 1, None))
            ranks.append(VertexRank(i, gm, multirate.radius(loop, loop.B_nominal, tick)))
            continue
        plant = delayed_plant(loop.A, loop.B, loop.timing)
        Az, Bz, K = np.asarray(plant.A), np.asarray(plant.B), law_gain(loop)
        loops = [_channel_loop(Az, Bz, K, j) for j in range(2)] + [(Az, Bz, K)]
        gm = min(gain_margins(*lp)[1] for lp in loops)
        ranks.append(VertexRank(i, gm, _radius(Az + Bz @ K)))
    return sorted(ranks, key=lambda r: (r.min_gain_margin, -r.spectral_radius))


def _meets(problem: LoopProblem, index: int, required: float) -> bool:
    try:
        return meets_gain_margin(loop_at(problem, index), required)
    except ConfigError:  # no steady state in the layer there: treat as failing
        return False


def _bisect(passes: Callable[[float], bool], good: float, bad: float, tol: float,
            geometric: bool) -> float:
    """Shrink ``[good, bad]`` (``passes(good)``, not ``passes(bad)``) to ``tol``; the good end."""
    while (abs(math.log(bad / good)) if geometric else abs(bad - good)) > tol:
        mid = math.sqrt(good * bad) if geometric else 0.5 * (good + bad)
        good, bad = (mid, bad) if passes(mid) else (good, mid)
    return good


def _crossing(passes: Callable[[float], bool], start: float, bolder: np.ndarray,
              safer: np.ndarray, tol: float, geometric: bool
              ) -> tuple[float, bool, float]:
    """The border along a parameter, searched from ``start``.

    If ``start`` passes, the first failure along ``bolder`` (values moving away from
    ``start`` towards less margin) is bracketed and bisected. Otherwise the first pass
    along ``safer`` is; with ``safer`` empty, the first pass along ``bolder`` is the lower
    end of a passing window whose upper end is then searched as from a passing start.

    Returns
    -------
    value, bracketed, window_start : float, bool, float
        The last passing value; ``bracketed`` False when nothing fails along ``bolder``
        (value = its end) or nothing passes (value NaN); ``window_start`` the first passing
        value of a window that does not contain ``start`` (else ``start``).
    """
    if passes(start):
        good = start
        for x in bolder:
            if not passes(float(x)):
                return _bisect(passes, good, float(x), tol, geometric), True, start
            good = float(x)
        return good, False, start
    bad = start
    if len(safer):
        for x in safer:
            if passes(float(x)):
                return _bisect(passes, float(x), bad, tol, geometric), True, start
            bad = float(x)
        return math.nan, False, start
    for i, x in enumerate(bolder):
        if passes(float(x)):
            low = _bisect(passes, float(x), bad, tol, geometric)
            value, bracketed, _ = _crossing(passes, float(x), bolder[i + 1:], safer, tol,
                                            geometric)
            return value, bracketed, low
        bad = float(x)
    return math.nan, False, start


@dataclass(frozen=True)
class Border:
    """A border value and where it was found.

    Attributes
    ----------
    value : float
        The border (the last value that meets the margin), in the parameter's unit; NaN
        if no value in the search range meets it.
    vertex : int
        The corner that limits it.
    bracketed : bool
        False when the search range did not contain the border.
    window_start : float
        Where the passing range starts when it does not contain the search's start (a
        latency window: too little latency can also fail, the sampled loop's flip mode),
        else the start itself.
    """

    value: float
    vertex: int
    bracketed: bool
    window_start: float = 0.0


def _border(make: Callable[[float], LoopProblem], start: float,
            grids: tuple[np.ndarray, np.ndarray], tol: float, geometric: bool,
            required: float, start_vertex: int, corners: int) -> Border:
    """Worst-vertex-first search (module docstring) of ``make(x)`` from ``start``.

    The border of the current worst corner is checked at every corner; where another
    fails, the search is repeated with the criterion "every corner meets it" (exact, slower;
    the corner that failed last is tried first).
    """
    value, bracketed, low = _crossing(lambda x: _meets(make(x), start_vertex, required),
                                      start, grids[0], grids[1], tol, geometric)
    if math.isnan(value):
        return Border(value, start_vertex, False, math.nan)
    failing = [i for i in range(corners) if not _meets(make(value), i, required)]
    if not failing:
        return Border(value, start_vertex, bracketed, low)
    order = [failing[0], start_vertex] + [i for i in range(corners)
                                          if i not in (failing[0], start_vertex)]

    def every_corner(x: float) -> bool:
        problem = make(x)
        for pos, i in enumerate(order):
            if not _meets(problem, i, required):
                order.insert(0, order.pop(pos))  # the failing corner is tried first next
                return False
        return True

    value, bracketed, low = _crossing(every_corner, start, grids[0], grids[1], tol, geometric)
    return Border(value, order[0], bracketed, low)


def largest_latency(problem: LoopProblem, required: float = 2.0, max_latency_s: float = 0.5,
                    start_vertex: int = 0) -> Border:
    """The largest latency [s] at which every corner has gain margin ``required``.

    Scanned from 0 in steps of T/8 up to ``max_latency_s``, bisected to 10 us; NaN if even
    no latency meets it.
    """
    step = problem.timing.period_s / 8
    grid = np.arange(step, max_latency_s + 0.5 * step, step)
    return _border(problem.with_latency, 0.0, (grid, np.array([])), 1e-5, False, required,
                   start_vertex, len(vertex_plants(problem)))


def smallest_layer_scale(problem: LoopProblem, required: float = 2.0,
                         start_vertex: int = 0) -> Border:
    """The smallest factor on both boundary layers with gain margin ``required`` everywhere.

    Searched from 1 (the problem's layers): down to 0.01 if they meet it, else up to 50
    for the first factor that does; bisected to 0.5 % relative.
    """
    grids = (np.geomspace(1.0, 0.01, 60)[1:], np.geomspace(1.0, 50.0, 50)[1:])
    return _border(problem.with_layer_scale, 1.0, grids, 5e-3, True, required, start_vertex,
                   len(vertex_plants(problem)))


def largest_gain_scale(problem: LoopProblem, required: float = 2.0,
                       start_vertex: int = 0) -> Border:
    """The largest factor on ``gamma``, ``rho`` and ``eta`` with margin ``required`` everywhere.

    Searched from 1 (the problem's gains): up to 50 if they meet it, else down to 0.02 for
    the first factor that does; bisected to 0.5 % relative.
    """
    grids = (np.geomspace(1.0, 50.0, 50)[1:], np.geomspace(1.0, 0.02, 50)[1:])
    return _border(problem.with_gain_scale, 1.0, grids, 5e-3, True, required, start_vertex,
                   len(vertex_plants(problem)))
