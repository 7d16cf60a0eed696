import math

import control as ct
import numpy as np
import pytest

from wmr_opt.analysis.discrete import delayed_plant, law_gain
from wmr_opt.analysis.margins import _channel_loop, loop_margins, meets_gain_margin
from wmr_opt.analysis.summary import surface_rates


def _loops(loop):
    sys = delayed_plant(loop.A, loop.B, loop.timing)
    Az, Bz, K = np.asarray(sys.A), np.asarray(sys.B), law_gain(loop)
    return sys.dt, Az, Bz, K


def test_gain_margins_agree_with_python_control(nominal, paper_problem, paper_d):
    """60 Hz, 10 ms: well-conditioned, python-control's crossings contain our margins."""
    loop = paper_problem(1 / 60, 0.01).linearize(nominal.as_vector(), paper_d)
    m = loop_margins(loop)
    dt, Az, Bz, K = _loops(loop)
    for i, name in enumerate(("u1", "u2")):
        A_i, B_i, K_i = _channel_loop(Az, Bz, K, i)
        gm, pm, *_ = ct.stability_margins(ct.ss(A_i, B_i, -K_i, 0, dt), returnall=True)
        assert np.min(np.abs(np.asarray(gm) / m.gain_margin[name] - 1)) < 1e-3
        assert np.min(np.abs(np.asarray(pm) - m.phase_margin_deg[name])) < 0.5
    assert m.stable and 3.0 < m.min_gain_margin < 5.0


def test_gain_margin_is_where_the_loop_goes_unstable(nominal, paper_problem, paper_d):
    loop = paper_problem(1 / 60, 0.005).linearize(nominal.as_vector(), paper_d)
    gm = loop_margins(loop).gain_margin["both"]
    _, Az, Bz, K = _loops(loop)
    radius = [np.max(np.abs(np.linalg.eigvals(Az + k * Bz @ K))) for k in (0.99 * gm, 1.01 * gm)]
    assert radius[0] < 1.0 < radius[1]
    assert meets_gain_margin(loop, 0.98 * gm) and not meets_gain_margin(loop, 1.02 * gm)


def test_issue_example_is_unstable_though_each_surface_is_not(nominal, paper_problem, paper_d):
    """Paper gains, Phi = (0.1, 0.3), 25 Hz, 40 ms: lambda T < 1 per surface, loop unstable."""
    problem = paper_problem(0.04, 0.04)
    rates = surface_rates(problem)
    assert rates["lambda1_T"] < 1 and rates["lambda2_T"] < 1
    m = loop_margins(problem.linearize(nominal.as_vector(), paper_d))
    assert not m.stable and m.spectral_radius > 1.05
    dominant = m.dominant_poles(0.04, 1)[0]
    assert dominant["s_re_1ps"] > 0 and 15 < abs(dominant["s_im_radps"]) < 30  # ~3.5 Hz
    assert m.min_gain_margin == 0.0 and math.isnan(m.phase_margin_deg["u1"])


def test_stable_counterpart_has_gain_margin_above_two(nominal, paper_problem, paper_d):
    m = loop_margins(paper_problem(1 / 60, 0.0).linearize(nominal.as_vector(), paper_d))
    assert m.stable and m.min_gain_margin > 2.0
    assert 30 < m.phase_margin_deg["u1"] < 90 and 30 < m.phase_margin_deg["u2"] < 90


@pytest.mark.parametrize("latency", [0.005, 0.01, 0.02])
def test_margin_falls_with_latency(latency, nominal, paper_problem, paper_d):
    """Beyond a few ms (below, the fractional delay moves the sampled zeros: the margin
    first rises from 5.4 at 0 ms to 9.9 at 4 ms at 60 Hz)."""
    loops = [paper_problem(1 / 60, x).linearize(nominal.as_vector(), paper_d)
             for x in (latency, latency + 0.005)]
    first, second = (loop_margins(lp).min_gain_margin for lp in loops)
    assert second < first
