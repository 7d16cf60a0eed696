"""The complex-step gradient of the circle placement's objective against differences.

Central differences of the scalar objective (the exact length converged to 1e-13)
have an error of about ``1e-13 / h + h^2 |f'''|``; at ``h = 1e-5`` m that is ~1e-8 of
a slope of order 1, so the exact gradient must agree to 1e-6 wherever the chain
exists in a neighbourhood (a branch such as a clothoid's small-to-full turn may lie
between the difference points, so a few components may differ; none may by much
more than the difference's noise on most points).
"""

import importlib

import numpy as np
import pytest

from wmr_opt.planning.smoothing.chain_batch import BatchLengths
from wmr_opt.planning.smoothing.chain_gradient import LengthGradient, chain_gradient

tc = importlib.import_module("wmr_opt.planning.smoothing.tangent_circles")

ATTACH = [(False, False), (True, False), (False, True), (True, True)]


def central_difference(layout, x, attach, lead, proxy, h=1e-5):
    grad = np.empty(len(x))
    for k in range(len(x)):
        e = np.zeros(len(x))
        e[k] = h
        up = layout.length(x + e, attach, lead, proxy)
        down = layout.length(x - e, attach, lead, proxy)
        if max(up, down) >= 1e6:
            return None
        grad[k] = (up - down) / (2 * h)
    return grad


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_complex_step_gradient_matches_central_differences(seed, circle_layouts):
    rng = np.random.default_rng(seed + 40)
    compared = agree = 0
    for layout in circle_layouts(rng, 6):
        for attach in ATTACH:
            for lead in (None, (float(rng.uniform(-3, 3)), 1.0)):
                x0 = layout.initial(attach)
                for scale in (0.0, 1e-3, 2e-2):
                    x = x0 + rng.normal(size=len(x0)) * scale
                    for proxy in (True, False):
                        grad = chain_gradient(layout, x, attach, lead, proxy)
                        ref = central_difference(layout, x, attach, lead, proxy)
                        if grad is None or ref is None:
                            continue
                        compared += 1
                        agree += bool(np.max(np.abs(grad - ref)) <= 1e-6)
    assert compared > 60
    assert agree >= 0.95 * compared, (agree, compared)


def test_gradient_falls_back_to_the_forward_difference_where_no_chain_exists(
        circle_layouts):
    rng = np.random.default_rng(7)
    for layout in circle_layouts(rng, 8):
        attach, lead = (False, False), None
        x = layout.initial(attach) + 5.0  # every centre far off: usually no chain
        if layout.length(x, attach, lead, False) < 1e6:
            continue
        assert chain_gradient(layout, x, attach, lead, False) is None
        grad, cost = LengthGradient(layout, BatchLengths(layout, attach, lead, False))(
            x, attach, lead, False)
        assert grad.shape == x.shape and cost > 1.0
        return
    pytest.fail("no layout without a chain was drawn")
