import dataclasses

import casadi as ca
import numpy as np
import pytest

from wmr_opt.analysis.linearize import (
    check_analysable,
    loop_functions,
    path_rhs_expr,
    world_state_expr,
)
from wmr_opt.analysis.motion import LoopTiming, SteadyMotion
from wmr_opt.control.smc import control_law
from wmr_opt.errors import ConfigError
from wmr_opt.trajectory import CircleTrajectory, LineTrajectory

PAPER_D = np.array([0.3, 0.3])
PAPER_MOTION = SteadyMotion(0.1, 2.0)


def _ref_vector(traj, t):
    r = traj.evaluate(np.array([t]))
    return np.array([*r.x[:, 0], *r.y[:, 0], *r.phi[:3, 0], 0.0])


def test_steady_state_holds_torque_at_minus_d_inside_the_layers(nominal, paper_problem):
    loop = paper_problem(0.04, 0.04).linearize(nominal.as_vector(), PAPER_D)
    np.testing.assert_allclose(loop.steady_input_Nm, -PAPER_D)
    np.testing.assert_allclose([loop.law_outputs["u1_Nm"], loop.law_outputs["u2_Nm"]],
                               -PAPER_D, atol=1e-9)
    assert abs(loop.law_outputs["s1_mps"]) < 0.1 and abs(loop.law_outputs["s2_radps"]) < 0.3
    # the robot turns with the reference, at a constant offset: xi' = 0 there
    f = loop_functions("nominal", 0, False)
    out = f(xi=loop.steady_state, u=-PAPER_D, hist=np.zeros((2, 1)), plant=nominal.as_vector(),
            d=PAPER_D, ref=PAPER_MOTION.reference_vector(), omega=0.2,
            cpar=paper_problem(0.04, 0.04).cpar, nominal=nominal.as_vector(), d_pred=[0, 0],
            period=0.04, tau=0.0)
    np.testing.assert_allclose(np.array(out["rhs"]).ravel(), 0.0, atol=1e-10)


def test_plant_jacobians_match_finite_differences(nominal, paper_problem):
    loop = paper_problem(0.04, 0.0).linearize(nominal.as_vector(), PAPER_D)
    xi, u = ca.SX.sym("xi", 5), ca.SX.sym("u", 2)
    rhs = ca.Function("f", [xi, u], [path_rhs_expr(xi, u, nominal.as_vector(), PAPER_D,
                                                   PAPER_MOTION.reference_vector(), 0.2)])
    x0 = loop.steady_state
    h = 1e-6
    fd = np.column_stack([(np.array(rhs(x0 + h * e, -PAPER_D)) -
                           np.array(rhs(x0 - h * e, -PAPER_D))).ravel() / (2 * h)
                          for e in np.eye(5)])
    np.testing.assert_allclose(loop.A, fd, atol=1e-7)
    np.testing.assert_allclose(loop.B[3, 0], nominal.b1)
    np.testing.assert_allclose(loop.B[4, 1], nominal.b2)


def test_law_slopes_equal_casadi_jacobian_without_disturbance(nominal, paper_problem):
    """With d = 0 the kinks of |fp|, |h| carry no weight: the mean slope is the Jacobian."""
    problem = paper_problem(0.04, 0.0)
    loop = problem.linearize(nominal.as_vector(), np.zeros(2))
    assert loop.kink_relative < 1e-5
    xi = ca.SX.sym("xi", 5)
    ref = PAPER_MOTION.reference_vector()
    law = control_law("nominal", True, True)(world_state_expr(xi, ca.DM(ref)), ref,
                                             problem.cpar, nominal.as_vector(), np.zeros(2))
    jac = ca.Function("j", [xi], [ca.jacobian(ca.vertcat(law[0], law[1]), xi)])
    np.testing.assert_allclose(loop.K_state, np.array(jac(loop.steady_state)), rtol=1e-5,
                               atol=1e-4)


def test_with_disturbance_the_kink_is_reported(nominal, paper_problem):
    loop = paper_problem(0.04, 0.0).linearize(nominal.as_vector(), PAPER_D)
    assert loop.kink_relative > 1e-3  # beta_max |fp| sat(s1/Phi1): s1 != 0 when d != 0


@pytest.mark.parametrize("t_s", [0.0, 3.7, 21.0])
def test_path_frame_is_time_invariant_on_a_circle(t_s, nominal, paper_problem):
    """The Jacobians at any instant of a real circle equal the canonical ones.

    (d = 0, so the law is smooth there and CasADi's Jacobian is the slope.)
    """
    traj = CircleTrajectory((0.3, 0.9), 0.5, 0.1, -np.pi / 2, 100.0)
    zero = np.zeros(2)
    base = paper_problem(0.04, 0.0).linearize(nominal.as_vector(), zero)
    fun = loop_functions("nominal", 0, False)
    out = fun(xi=base.steady_state, u=zero, hist=np.zeros((2, 1)),
              plant=nominal.as_vector(), d=zero, ref=_ref_vector(traj, t_s), omega=0.2,
              cpar=paper_problem(0.04, 0.0).cpar, nominal=nominal.as_vector(),
              d_pred=[0, 0], period=0.04, tau=0.0)
    np.testing.assert_allclose(np.array(out["A"]), base.A, atol=1e-9)
    np.testing.assert_allclose(np.array(out["rhs"]).ravel(), 0.0, atol=1e-10)
    np.testing.assert_allclose(np.array(out["u_law"]).ravel(), 0.0, atol=1e-8)
    np.testing.assert_allclose(np.array(out["Kx"]), base.K_state, rtol=1e-5, atol=1e-3)


def test_line_reference_has_zero_yaw_rate(nominal, paper_problem):
    problem = dataclasses.replace(paper_problem(0.04, 0.0), motion=SteadyMotion(0.1, 0.0))
    loop = problem.linearize(nominal.as_vector(), PAPER_D)
    assert loop.steady_state[4] == 0.0
    traj = LineTrajectory((1.0, -2.0), 0.8, 0.1, 100.0)
    np.testing.assert_allclose(_ref_vector(traj, 0.0)[[1, 5]],
                               0.1 * np.array([np.cos(0.8), np.sin(0.8)]))


def test_sign_switching_is_refused(paper_problem):
    cpar = paper_problem(0.04, 0.0, layer=(0.0, 0.0)).cpar
    with pytest.raises(ConfigError, match="boundary_layer.*sign"):
        check_analysable(cpar, PAPER_MOTION)


def test_unequal_gammas_on_a_circle_are_refused(nominal, paper_problem):
    problem = paper_problem(0.04, 0.0)
    problem = dataclasses.replace(problem, controller=dataclasses.replace(
        problem.controller, gamma=(5.0, 4.0)))
    with pytest.raises(ConfigError, match="gamma1 = gamma2"):
        problem.linearize(nominal.as_vector(), PAPER_D)
    line = dataclasses.replace(problem, motion=SteadyMotion(0.1, 0.0))
    assert line.linearize(nominal.as_vector(), PAPER_D).A.shape == (5, 5)


def test_timing_splits_latency(paper_problem):
    t = LoopTiming(0.04, 0.05)
    assert t.whole_periods == 1 and t.fraction_s == pytest.approx(0.01)
    t = LoopTiming(1 / 30, 2 / 30)
    assert t.whole_periods == 2 and t.fraction_s == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ConfigError, match="latency"):
        LoopTiming(0.04, -0.01)
