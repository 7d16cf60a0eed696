import numpy as np
from scipy.integrate import solve_ivp

from wmr_opt.model.dynamics import cartesian_dynamics, reduced_dynamics, reduced_rhs
from wmr_opt.model.params import RobotParams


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
