import control as ct
import numpy as np
import pytest
from scipy.linalg import expm

from wmr_opt.analysis.discrete import delayed_plant, law_gain
from wmr_opt.analysis.motion import LoopTiming
from wmr_opt.model.params import PlantBatch


def _fine_response(A, B, T, L, inputs, sub=8):
    """xi(kT) for u_k applied over [kT + L, (k+1)T + L), integrated on a grid of T/sub."""
    h = T / sub
    n, m = B.shape
    big = expm(np.block([[A, B], [np.zeros((m, n + m))]]) * h)
    phi, gam = big[:n, :n], big[:n, n:]
    delay = round(L / h)
    xi, out = np.zeros(n), []
    for j in range(len(inputs) * sub):
        if j % sub == 0:
            out.append(xi.copy())
        k = (j - delay) // sub  # the frame whose torque is held at t = j h
        u = inputs[k] if k >= 0 else np.zeros(m)
        xi = phi @ xi + gam @ u
    return np.array(out)


@pytest.mark.parametrize("latency_steps", [0, 3, 8, 11, 19])
def test_delayed_plant_matches_a_fine_simulation(latency_steps, nominal, paper_problem, paper_d):
    T = 0.04
    L = latency_steps * T / 8
    loop = paper_problem(T, L).linearize(nominal.as_vector(), paper_d)
    sys = delayed_plant(loop.A, loop.B, LoopTiming(T, L))
    rng = np.random.default_rng(3)
    inputs = rng.normal(size=(30, 2))
    z = np.zeros(sys.nstates)
    coarse = []
    for u in inputs:
        coarse.append(z[:5].copy())
        z = np.asarray(sys.A) @ z + np.asarray(sys.B) @ u
    np.testing.assert_allclose(np.array(coarse), _fine_response(loop.A, loop.B, T, L, inputs),
                               rtol=1e-9, atol=1e-12)


def test_no_latency_is_python_control_c2d(nominal, paper_problem, paper_d):
    loop = paper_problem(0.04, 0.0).linearize(nominal.as_vector(), paper_d)
    sys = delayed_plant(loop.A, loop.B, LoopTiming(0.04, 0.0))
    ref = ct.c2d(ct.ss(loop.A, loop.B, np.eye(5), 0), 0.04)
    np.testing.assert_allclose(np.asarray(sys.A)[:5, :5], ref.A, atol=1e-14)
    np.testing.assert_allclose(np.asarray(sys.B)[:5], ref.B, atol=1e-14)


def _closed_poles(loop):
    sys = delayed_plant(loop.A, loop.B, loop.timing)
    poles = np.linalg.eigvals(np.asarray(sys.A) + np.asarray(sys.B) @ law_gain(loop))
    poles = poles[np.abs(poles) > 0.05]  # the delay's zero poles (Jordan blocks) left out
    return poles[np.lexsort((poles.imag, np.round(poles.real, 8)))]


@pytest.mark.parametrize("latency", [0.04, 0.053])
def test_prediction_cancels_the_latency_for_the_nominal_plant(latency, nominal, paper_problem):
    """Nominal plant, d = 0: the predicted loop has the poles of the loop without latency."""
    zero = np.zeros(2)
    plain = paper_problem(0.04, 0.0).linearize(nominal.as_vector(), zero)
    pred = paper_problem(0.04, latency, predict=True).linearize(nominal.as_vector(), zero)
    np.testing.assert_allclose(pred.steady_state, plain.steady_state, atol=1e-9)
    # the predictor is RK4 with T/8 steps, the plant exact: fast poles agree to ~1e-5
    a, b = _closed_poles(pred), _closed_poles(plain)
    np.testing.assert_allclose(a, b, atol=1e-5)
    np.testing.assert_allclose(np.max(np.abs(a)), np.max(np.abs(b)), atol=1e-7)


def test_prediction_does_not_cancel_for_another_plant(paper_problem, nominal):
    box_corner = paper_problem(0.04, 0.0).box.vertices(nominal)
    other = box_corner.params[0]  # lighter, smaller robot than the model
    zero = np.zeros(2)
    plain = paper_problem(0.04, 0.0).linearize(other, zero)
    pred = paper_problem(0.04, 0.04, predict=True).linearize(other, zero)
    a, b = _closed_poles(pred), _closed_poles(plain)
    assert a.shape != b.shape or np.max(np.abs(a - b)) > 1e-4
    assert isinstance(box_corner, PlantBatch)


def test_multirate_loop_of_the_nominal_plant_is_the_ideal_tick_loop(nominal, paper_problem):
    """The estimate carried with the nominal model is exact for the nominal plant (d = 0):
    the monodromy has the poles of the ideal loop at the tick, over one frame period."""
    import dataclasses

    from wmr_opt.analysis.discrete import _zoh
    from wmr_opt.analysis.multirate import frame_poles

    problem = paper_problem(0.04, 0.053, predict=True)
    problem = dataclasses.replace(problem, timing=dataclasses.replace(problem.timing,
                                                                      law_period_s=0.001))
    loop = problem.linearize(nominal.as_vector(), np.zeros(2))
    A_h, B_h = _zoh(loop.A, loop.B, 0.001)
    ideal = np.linalg.eigvals(np.linalg.matrix_power(A_h + B_h @ loop.K_state, 40))
    poles = frame_poles(loop, loop.B_nominal, 0.001)
    big = poles[np.abs(poles) > 1e-3]
    np.testing.assert_allclose(np.sort(np.abs(big))[::-1], np.sort(np.abs(ideal))[::-1],
                               rtol=1e-8)
