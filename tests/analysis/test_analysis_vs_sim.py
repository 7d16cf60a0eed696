"""The linear prediction against the plain nonlinear simulation of the sampled, delayed loop."""

import numpy as np
import pytest

from wmr_opt.analysis.border import largest_latency
from wmr_opt.analysis.check import canonical_reference, check_points
from wmr_opt.analysis.loopsim import LoopSimInputs, simulate_sampled_loop, state_from_path_frame
from wmr_opt.analysis.margins import loop_margins


def _run_from(problem, plant, d, xi0, duration_s=15.0):
    ref = canonical_reference(problem, duration_s + 5.0)
    inputs = LoopSimInputs(plant[None], d[None], problem.cpar[None],
                           state_from_path_frame(xi0[None], ref, 0.0), -d[None],
                           problem.nominal.as_vector())
    return simulate_sampled_loop(ref, inputs, problem.timing, duration_s)


def test_issue_example_predicted_unstable_and_simulated_diverges(nominal, paper_problem,
                                                                 paper_d):
    problem = paper_problem(0.04, 0.04)
    loop = problem.linearize(nominal.as_vector(), paper_d)
    assert not loop_margins(loop).stable
    xi0 = loop.steady_state + np.array([0.0, 0.01, 0.0, 0.0, 0.0])  # 1 cm across the path
    result = _run_from(problem, nominal.as_vector(), paper_d, xi0)
    assert result.diverged[0]  # beyond 0.5 m


def test_stable_counterpart_tracks(nominal, paper_problem, paper_d):
    problem = paper_problem(1 / 60, 0.0)
    loop = problem.linearize(nominal.as_vector(), paper_d)
    assert loop_margins(loop).min_gain_margin > 2.0
    xi0 = loop.steady_state + np.array([0.0, 0.01, 0.0, 0.0, 0.0])
    result = _run_from(problem, nominal.as_vector(), paper_d, xi0)
    assert not result.diverged[0]
    # it settles on the predicted steady offset (the boundary layer's: about 1.6 mm behind)
    final = result.path_error_m[-1, 0]
    np.testing.assert_allclose(final, loop.steady_state[:2], atol=2e-5)
    assert result.window_max_error_m(10.0)[0] < 2e-3


def test_prediction_cancels_the_latency_in_simulation(nominal, paper_problem, paper_d):
    """25 Hz, 40 ms with prediction: predicted stable, and the robot is not lost."""
    problem = paper_problem(0.04, 0.04, predict=True)
    loop = problem.linearize(nominal.as_vector(), paper_d)
    assert loop_margins(loop).stable
    xi0 = loop.steady_state + np.array([0.0, 1e-4, 0.0, 0.0, 0.0])
    result = _run_from(problem, nominal.as_vector(), paper_d, xi0, duration_s=10.0)
    assert not result.diverged[0]
    dev = result.deviation_m(loop.steady_state[None, :2])[:, 0]
    assert dev[-1] < 0.1 * dev[0]


@pytest.mark.parametrize("period_s", [0.04, 1 / 30])
def test_prediction_and_simulation_agree_away_from_the_border(period_s, nominal, paper_problem,
                                                              paper_d):
    """Points at 0.6x and 1.4x the predicted border latency, three boundary layers."""
    problem = paper_problem(period_s, 0.0)
    points = []
    for scale in (0.5, 1.0, 2.0):
        border = largest_latency(problem.with_layer_scale(scale), 1.0)
        assert border.bracketed and border.window_start == 0.0
        points += [(0.6 * border.value, scale), (1.4 * border.value, scale)]
    results = check_points(problem, nominal.as_vector(), paper_d, points,
                           perturbation_m=1e-5, duration_s=8.0)
    for r in results:
        expected = "stable" if r["predicted_stable"] else "unstable"
        assert r["simulated"] == expected, r
    assert [r["predicted_stable"] for r in results] == [True, False] * 3


def test_a_thin_layer_fails_at_too_little_latency_in_both(nominal, paper_problem, paper_d):
    """Phi x 0.25 at 25 Hz: the flip mode (z < -1) at L = 0, stable at 10 ms, not at 20 ms."""
    problem = paper_problem(0.04, 0.0).with_layer_scale(0.25)
    border = largest_latency(problem, 1.0)
    assert 0.003 < border.window_start < 0.009 < 0.011 < border.value < 0.013
    results = check_points(problem, nominal.as_vector(), paper_d,
                           [(0.0, 1.0), (0.01, 1.0), (0.02, 1.0)], perturbation_m=1e-5)
    assert [r["predicted_stable"] for r in results] == [False, True, False]
    assert [r["simulated"] for r in results] == ["unstable", "stable", "unstable"]


def test_plain_simulation_refuses_the_multirate_prediction(nominal, paper_problem, paper_d):
    import dataclasses

    from wmr_opt.errors import ConfigError

    problem = paper_problem(0.04, 0.04, predict=True)
    problem = dataclasses.replace(problem, timing=dataclasses.replace(problem.timing,
                                                                      law_period_s=0.001))
    with pytest.raises(ConfigError, match="kernel"):
        check_points(problem, nominal.as_vector(), paper_d, [(0.04, 1.0)])
