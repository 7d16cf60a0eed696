"""The attached modes of the circle placement are skipped where no angle can work."""

import math

import numpy as np
import pytest

from wmr_opt.planning.smoothing.budget import WorkBudget
from wmr_opt.planning.smoothing.tangent_circles import _CircleLayout, _place_circles


def _layout(start, vertices, radius=0.101, inset=1e-4):
    """One circle (group 0) round ``vertices``, the goal far away."""
    vertices = np.asarray(vertices, dtype=float)
    return _CircleLayout(np.asarray(start, dtype=float), np.array([5.0, 0.0]), radius, inset,
                         np.array([1.0]), np.array([0.3]), np.zeros(len(vertices), dtype=int),
                         vertices, [vertices.mean(axis=0) + [0.0, 0.05]], 100.0)


def _best_containment(layout, attach):
    """The largest over a dense set of angles of the worst vertex's containment [m^2]."""
    t = np.linspace(-math.pi, math.pi, 20001)
    return max(float(np.min(layout.containment(np.array([a]), attach))) for a in t)


@pytest.mark.parametrize("seed", range(20))
def test_cannot_attach_only_where_every_angle_violates_the_containment(seed):
    rng = np.random.default_rng(seed)
    r = 0.101
    start = rng.uniform(-1, 1, 2)
    # a group of 1-3 vertices, the farthest between 1.5 r and 2.5 r from the start
    far = start + rng.uniform(1.5, 2.5) * r * np.array([1.0, 0.0])
    group = [far] + [far + rng.uniform(-0.02, 0.02, 2) for _ in range(rng.integers(0, 3))]
    layout = _layout(start, group, r)
    attach = (True, False)
    if layout.cannot_attach(attach):
        assert _best_containment(layout, attach) < -1e-12
    else:  # near the bound: some angle comes close to feasible
        assert _best_containment(layout, attach) > -0.02 * r * r
    assert not layout.cannot_attach((False, False))  # nothing attached: nothing to say


def test_both_verdicts_occur_and_a_skipped_mode_costs_nothing():
    r, inset = 0.101, 1e-4
    near = _layout((0.0, 0.0), [[1.9 * r, 0.0]], r, inset)
    far = _layout((0.0, 0.0), [[2.1 * r, 0.0]], r, inset)
    assert not near.cannot_attach((True, False))
    assert far.cannot_attach((True, False))
    assert _best_containment(near, (True, False)) >= 0.0
    # the chain of the starting centres exists, so the skip is what saves the budget
    assert far.chain(far.initial((True, False)), (True, False), None) is not None
    budget = WorkBudget(1000.0)
    assert _place_circles(far, (True, False), None, budget) == (None, None)
    assert budget.spent == 0.0
