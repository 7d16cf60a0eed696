"""Every form of the tangent chain agrees with its one definition (issue 23).

The chain is defined once for scalars (``chain_length.settle``: its length and the
pieces ``tangent_circles`` builds are both of it) and once for arrays
(``chain_batch.chain_rows``), the latter run in two algebras: real (the batched
lengths, bit for bit the scalar ones, ``test_planning_smoothing_fast.py``) and
complex steps (the gradient). Here the complex form's values agree with the scalar
definition to 1e-12 relative, its derivatives with the definition's central
differences, and the pieces' length with the definition's length exactly.
"""

import numpy as np
import pytest

from wmr_opt.planning.smoothing.chain_batch import COMPLEX_STEP, REAL, chain_rows
from wmr_opt.planning.smoothing.chain_gradient import chain_gradient
from wmr_opt.planning.smoothing.constants import TUNING
from wmr_opt.planning.smoothing.corners import _BackwardArcError

ATTACH = [(False, False), (True, False), (False, True), (True, True)]


def _cases(rng, circle_layouts):
    """Random chains: layouts, attachments, lead-ins, points near the start, proxy or not."""
    for layout in circle_layouts(rng, 6):
        for attach in ATTACH:
            for lead in (None, (float(rng.uniform(-3, 3)), 1.0), (0.5, -1.0)):
                x0 = layout.initial(attach)
                for scale in (0.0, 1e-3, 3e-2):
                    for proxy in (True, False):
                        yield layout, x0 + rng.normal(size=len(x0)) * scale, attach, lead, \
                            proxy


@pytest.mark.parametrize("seed", [0, 1])
def test_the_complex_form_s_values_agree_with_the_definition(seed, circle_layouts):
    rng = np.random.default_rng(seed + 70)
    compared = worst = 0.0
    for layout, x, attach, lead, proxy in _cases(rng, circle_layouts):
        want = layout.length(x, attach, lead, proxy)  # the scalar definition
        z = x[None, :] + 1j * TUNING.complex_step * np.eye(max(len(x), 1))[:, :len(x)]
        total, valid, _ = chain_rows(COMPLEX_STEP, layout, z, attach, lead, proxy)
        real, real_valid, _ = chain_rows(REAL, layout, x[None, :], attach, lead, proxy)
        assert bool(valid.all()) == bool(real_valid[0])  # the same branches
        if not valid.all():
            continue
        assert want < TUNING.failed_length_m
        rel = np.max(np.abs(total.real - want)) / want
        worst = max(worst, rel)
        compared += 1
    assert compared > 100
    print(f"complex form vs definition: {compared:.0f} chains, worst relative {worst:.2e}")
    assert worst <= 1e-12, worst


def test_the_gradient_is_the_definition_s_derivative(circle_layouts):
    rng = np.random.default_rng(81)
    compared = agree = 0
    for layout, x, attach, lead, proxy in _cases(rng, circle_layouts):
        grad = chain_gradient(layout, x, attach, lead, proxy)
        if grad is None or not len(x):
            continue
        h = 1e-6
        ref = np.empty(len(x))
        for k in range(len(x)):
            e = np.zeros(len(x))
            e[k] = h
            up, down = layout.length(x + e, attach, lead, proxy), \
                layout.length(x - e, attach, lead, proxy)
            ref[k] = (up - down) / (2 * h) if max(up, down) < TUNING.failed_length_m \
                else np.nan
        if np.any(np.isnan(ref)):
            continue
        compared += 1
        agree += bool(np.max(np.abs(grad - ref)) <= 1e-6 * max(1.0, np.max(np.abs(ref))))
    assert compared > 60
    assert agree >= 0.95 * compared, (agree, compared)


@pytest.mark.parametrize("seed", [2])
def test_the_pieces_are_of_the_defined_chain(seed, circle_layouts):
    rng = np.random.default_rng(seed + 90)
    built = 0
    for layout, x, attach, lead, proxy in _cases(rng, circle_layouts):
        if proxy:
            continue
        try:
            chain = layout.chain(x, attach, lead)
        except _BackwardArcError:  # no chain either way
            continue
        want = layout.scalar_length(x, attach, lead)
        assert (chain is None) == (want is None)
        if chain is not None:
            assert chain[0] == want  # bit for bit
            assert abs(sum(p.length for p in chain[1]) - want) <= 1e-12 * want
            built += 1
    assert built > 50
