"""The Monte Carlo draw and its two-sided Clopper-Pearson interval, tested directly."""

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binom

from wmr_opt.sim.scenario import load_scenario, scenario_from_dict
from wmr_opt.study.evaluate import draw_samples
from wmr_opt.study.montecarlo import clopper_pearson_interval

PAPER = Path(__file__).resolve().parents[2] / "studies" / "paper.toml"


@pytest.fixture(scope="module")
def scenario():
    """The paper scenario with a disturbance box of (0.5, 0.3) N m."""
    base = load_scenario(PAPER).resolved
    base["uncertainty"]["d_max_Nm"] = [0.5, 0.3]
    return scenario_from_dict(base, base_dir=PAPER.parent)


def _box(scn):
    nom = scn.nominal.as_vector()
    w = scn.uncertainty.relative_half_widths
    return nom * (1 - w), nom * (1 + w)


@pytest.mark.parametrize("amplitude_max", [[0.2, 0.1], [0.0, 0.0], [0.9, 0.3]])
def test_draw_samples_lie_in_the_box_and_bound_the_disturbance(scenario, amplitude_max):
    n = 4000
    plants, amp = draw_samples(scenario, n, 17, amplitude_max)
    lo, hi = _box(scenario)
    assert plants.params.shape == (n, 5) and amp.shape == (n, 2)
    assert np.all(plants.params >= lo) and np.all(plants.params <= hi)
    assert np.all(plants.params[:, 4] == scenario.nominal.as_vector()[4])  # exact inertia
    # the draw covers the box (uniform): every parameter comes within 1 % of both ends
    span = hi[:4] - lo[:4]
    assert np.all(plants.params[:, :4].min(axis=0) - lo[:4] < 0.01 * span)
    assert np.all(hi[:4] - plants.params[:, :4].max(axis=0) < 0.01 * span)
    dmax = np.array([0.5, 0.3])
    amax = np.minimum(amplitude_max, dmax)  # an amplitude above d_max is capped
    assert np.all(amp >= 0) and np.all(amp <= amax)
    # d(t) = constant + a sin(2 pi f t) over whole periods: |d(t)| <= d_max at every t
    phase = np.linspace(0.0, 2 * math.pi, 721)
    d_t = plants.disturbance_Nm[:, :, None] + amp[:, :, None] * np.sin(phase)
    assert np.all(np.abs(d_t) <= dmax[None, :, None] + 1e-12)
    # the bound is used, not only respected: the worst sample comes within 2 % of it
    assert np.all(np.abs(d_t).max(axis=(0, 2)) > 0.98 * dmax)


def test_draw_samples_are_reproducible_from_the_seed(scenario):
    a_plants, a_amp = draw_samples(scenario, 50, 3, [0.2, 0.1])
    b_plants, b_amp = draw_samples(scenario, 50, 3, [0.2, 0.1])
    c_plants, c_amp = draw_samples(scenario, 50, 4, [0.2, 0.1])
    assert np.array_equal(a_plants.params, b_plants.params)
    assert np.array_equal(a_plants.disturbance_Nm, b_plants.disturbance_Nm)
    assert np.array_equal(a_amp, b_amp)
    # another seed: every sample differs in every drawn quantity
    assert np.all(a_plants.params[:, :4] != c_plants.params[:, :4])
    assert np.all(a_plants.disturbance_Nm != c_plants.disturbance_Nm)
    assert np.all(a_amp != c_amp)


@pytest.mark.parametrize(("k", "n", "conf"), [
    (1, 10, 0.95), (3, 50, 0.95), (17, 200, 0.9), (50, 1000, 0.99), (9, 10, 0.95)])
def test_clopper_pearson_interval_solves_the_coverage_equations(k, n, conf):
    lo, hi = clopper_pearson_interval(k, n, conf)
    alpha = 1 - conf
    assert 0 < lo < k / n < hi < 1
    # lower end: P(X >= k | lo) = alpha / 2; upper end: P(X <= k | hi) = alpha / 2
    assert binom.sf(k - 1, n, lo) == pytest.approx(alpha / 2, abs=1e-10)
    assert binom.cdf(k, n, hi) == pytest.approx(alpha / 2, abs=1e-10)


@pytest.mark.parametrize("n", [1, 32, 1000])
def test_clopper_pearson_interval_at_zero_and_all_failures(n):
    lo, hi = clopper_pearson_interval(0, n)
    assert lo == 0.0
    assert hi == pytest.approx(1 - 0.025 ** (1 / n), rel=1e-9)  # P(X = 0 | hi) = 2.5 %
    lo, hi = clopper_pearson_interval(n, n)
    assert hi == 1.0
    assert lo == pytest.approx(0.025 ** (1 / n), rel=1e-9)  # P(X = n | lo) = 2.5 %
