import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from wmr_opt.model.dynamics import (
    MAX_STAGE_TURN_RAD,
    cartesian_dynamics,
    reduced_dynamics,
    reduced_rhs,
    rk4_step_expr,
    rk4_step_small_turn_expr,
    small_turn,
)
from wmr_opt.model.params import RobotParams, b2_of


def _inputs(t):
    return np.array([2.0 * np.sin(0.7 * t) + 0.5, 1.5 * np.cos(1.3 * t)])


def test_casadi_and_numpy_reduced_agree():
    rng = np.random.default_rng(0)
    f = reduced_dynamics()
    for _ in range(20):
        q, u, d = rng.normal(size=5), rng.normal(size=2), rng.normal(size=2)
        p = RobotParams(wheel_inertia_kgm2=0.006).as_vector() * rng.uniform(0.8, 1.2, 5)
        a = np.array(f(q, u, d, p)).ravel()
        b = reduced_rhs(q[None], u[None], d[None], p[None])[0]
        assert np.allclose(a, b, rtol=1e-14, atol=1e-14)


def test_reduced_and_cartesian_forms_agree_along_a_trajectory():
    params = RobotParams(wheel_inertia_kgm2=0.006).as_vector()
    d = np.array([0.3, -0.2])
    sol = solve_ivp(lambda t, q: reduced_rhs(q[None], _inputs(t)[None], d[None], params[None])[0],
                    (0, 5), [0.1, -0.2, 0.3, 0.05, 0.0], rtol=1e-11, atol=1e-12,
                    dense_output=True)
    cart = cartesian_dynamics()
    h = 1e-4
    for t in np.linspace(0.5, 4.5, 25):
        q = sol.sol(t)
        x, y, phi, v, w = q
        z = np.array([x, y, phi])
        zd = np.array([v * np.cos(phi), v * np.sin(phi), w])
        zdd = np.array(cart(z, zd, _inputs(t), d, params)).ravel()
        # central differences of the reduced model's velocities
        def vel(tt):
            qq = sol.sol(tt)
            return np.array([qq[3] * np.cos(qq[2]), qq[3] * np.sin(qq[2]), qq[4]])
        fd = (vel(t + h) - vel(t - h)) / (2 * h)
        assert np.allclose(zdd, fd, atol=1e-6), (t, zdd, fd)
        # the lateral no-slip constraint holds along the motion
        assert abs(zd[0] * np.sin(phi) - zd[1] * np.cos(phi)) < 1e-12


def test_the_small_turn_step_is_the_rk4_step_for_turns_up_to_its_bound():
    """One sine and cosine by the angle sum: the same step, to rounding, while every stage
    turns at most MAX_STAGE_TURN_RAD; beyond, its polynomials drift (why the kernel then
    takes the full step)."""
    q, u, p = ca.SX.sym("q", 5), ca.SX.sym("u", 2), ca.SX.sym("p", 5)
    d, h = ca.SX.sym("d", 2), ca.SX.sym("h")
    full = ca.Function("f", [q, u, d, p, h], [rk4_step_expr(q, u, (d, d, d), p, h)])
    small = ca.Function("s", [q, u, d, p, h], list(rk4_step_small_turn_expr(q, u, (d, d, d),
                                                                             p, h)))
    params = [4.5, 0.1, 0.03, 0.15, 0.001]
    rng = np.random.default_rng(4)
    h_s = 0.001
    for w in [0.0, 0.3, -2.0, 50.0, -199.0, 399.0]:  # largest turn h w, up to 0.399 rad
        for phi in rng.uniform(-40.0, 40.0, 20):
            state = [0.3, -0.2, phi, 0.2, w]
            want = np.asarray(full(state, [0.8, -0.6], [0.1, -0.2], params, h_s)).ravel()
            got, turn = small(state, [0.8, -0.6], [0.1, -0.2], params, h_s)
            got = np.asarray(got).ravel()
            w3 = w + 0.5 * h_s * float(b2_of(*params)) * (-0.6 - 0.2)
            assert float(turn) == pytest.approx(max(abs(0.5 * h_s * w), abs(h_s * w3)),
                                                rel=1e-12)
            assert np.max(np.abs(got - want) / np.maximum(1.0, np.abs(want))) <= 1e-14


def test_the_small_turn_polynomials_are_exact_to_an_ulp_up_to_the_bound_only():
    delta = ca.SX.sym("delta")
    f = ca.Function("t", [delta], list(small_turn(delta)))
    inside = np.linspace(-MAX_STAGE_TURN_RAD, MAX_STAGE_TURN_RAD, 2001)
    s, c = (np.asarray(v).ravel() for v in f.map(inside.size)(inside))
    assert np.max(np.abs(s - np.sin(inside))) <= 2.3e-16
    assert np.max(np.abs(c - np.cos(inside))) <= 2.3e-16
    beyond = np.linspace(2.0 * MAX_STAGE_TURN_RAD - 0.01, 2.0 * MAX_STAGE_TURN_RAD, 11)
    s, c = (np.asarray(v).ravel() for v in f.map(beyond.size)(beyond))
    assert np.min(np.abs(c - np.cos(beyond))) > 1e-14  # why the kernel then steps in full
