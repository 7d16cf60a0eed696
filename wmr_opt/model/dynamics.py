"""Dynamics of the differential-drive robot (docs/equations.md §1), symbolic and numeric.

State ``q = [x, y, phi, v, w]``: position of the axle midpoint [m], heading [rad],
forward speed [m/s], yaw rate [rad/s]. Inputs ``u = [u1, u2] = [tau1 + tau2, tau1 - tau2]``
[N m] and disturbance ``d`` [N m] enter as ``u + d``. Parameters are in
:data:`wmr_opt.model.params.PARAMETER_NAMES` order.

Every CasADi function here has a NumPy twin, and the tests check one against the other.
"""

from __future__ import annotations

from functools import cache

import casadi as ca
import numpy as np

from wmr_opt.model.params import b1_of, b2_of


def reduced_rhs_expr(q: ca.SX, u: ca.SX, d: ca.SX, params: ca.SX) -> ca.SX:
    """Right-hand side of the reduced dynamics, docs/equations.md §1a, as a CasADi expression.

    ``xd = v cos(phi)``, ``yd = v sin(phi)``, ``phid = w``, ``vd = b1 (u1 + d1)``,
    ``wd = b2 (u2 + d2)``.
    """
    m, inertia, r, b, iw = (params[i] for i in range(5))
    b1 = b1_of(m, inertia, r, b, iw)
    b2 = b2_of(m, inertia, r, b, iw)
    phi, v, w = q[2], q[3], q[4]
    return ca.vertcat(v * ca.cos(phi), v * ca.sin(phi), w, b1 * (u[0] + d[0]),
                      b2 * (u[1] + d[1]))


@cache
def reduced_dynamics() -> ca.Function:
    """CasADi function ``qdot = F(q[5], u[2], d[2], params[5])`` (docs/equations.md §1a)."""
    q, u, d, p = ca.SX.sym("q", 5), ca.SX.sym("u", 2), ca.SX.sym("d", 2), ca.SX.sym("p", 5)
    return ca.Function("reduced_dynamics", [q, u, d, p], [reduced_rhs_expr(q, u, d, p)],
                       ["q", "u", "d", "params"], ["qdot"])


@cache
def cartesian_dynamics() -> ca.Function:
    """CasADi function ``zdd = f(z, zd) + g(z) (u + d)`` (docs/equations.md §1b, corrected).

    ``f(z, zd) = v w [-sin(phi), cos(phi), 0]`` with ``v = xd cos(phi) + yd sin(phi)``
    and ``w = phid``; ``g(z) = [[b1 cos(phi), 0], [b1 sin(phi), 0], [0, b2]]``.
    """
    z, zd = ca.SX.sym("z", 3), ca.SX.sym("zd", 3)
    u, d, p = ca.SX.sym("u", 2), ca.SX.sym("d", 2), ca.SX.sym("p", 5)
    m, inertia, r, b, iw = (p[i] for i in range(5))
    b1 = b1_of(m, inertia, r, b, iw)
    b2 = b2_of(m, inertia, r, b, iw)
    phi = z[2]
    v = zd[0] * ca.cos(phi) + zd[1] * ca.sin(phi)
    w = zd[2]
    drift = v * w * ca.vertcat(-ca.sin(phi), ca.cos(phi), 0)
    g = ca.vertcat(ca.horzcat(b1 * ca.cos(phi), 0), ca.horzcat(b1 * ca.sin(phi), 0),
                   ca.horzcat(0, b2))
    return ca.Function("cartesian_dynamics", [z, zd, u, d, p], [drift + g @ (u + d)],
                       ["z", "zd", "u", "d", "params"], ["zdd"])


def reduced_rhs(q: np.ndarray, u: np.ndarray, d: np.ndarray, params: np.ndarray) -> np.ndarray:
    """NumPy twin of :func:`reduced_dynamics`, batch dimension first.

    Parameters
    ----------
    q : numpy.ndarray
        States, shape ``(N, 5)`` [m, m, rad, m/s, rad/s].
    u, d : numpy.ndarray
        Inputs and disturbances, shape ``(N, 2)`` [N m].
    params : numpy.ndarray
        Parameters, shape ``(N, 5)`` (SI).

    Returns
    -------
    numpy.ndarray
        ``dq/dt``, shape ``(N, 5)``.
    """
    m, inertia, r, b, iw = params.T
    b1 = b1_of(m, inertia, r, b, iw)
    b2 = b2_of(m, inertia, r, b, iw)
    phi, v, w = q[:, 2], q[:, 3], q[:, 4]
    return np.stack([v * np.cos(phi), v * np.sin(phi), w, b1 * (u[:, 0] + d[:, 0]),
                     b2 * (u[:, 1] + d[:, 1])], axis=1)


def rk4_step_expr(q: ca.SX, u: ca.SX, d_stages: tuple[ca.SX, ca.SX, ca.SX], params: ca.SX,
                  h: ca.SX) -> ca.SX:
    """One classical RK4 step of the reduced dynamics with the input held (ZOH).

    Parameters
    ----------
    q : casadi.SX
        State at the start of the step.
    u : casadi.SX
        Input held over the step [N m].
    d_stages : tuple of casadi.SX
        Disturbance at the start, the midpoint and the end of the step [N m].
    params : casadi.SX
        Plant parameters.
    h : casadi.SX
        Step [s].
    """
    d0, dm, d1 = d_stages
    k1 = reduced_rhs_expr(q, u, d0, params)
    k2 = reduced_rhs_expr(q + 0.5 * h * k1, u, dm, params)
    k3 = reduced_rhs_expr(q + 0.5 * h * k2, u, dm, params)
    k4 = reduced_rhs_expr(q + h * k3, u, d1, params)
    return q + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


#: Largest heading turn [rad] of an RK4 stage for :func:`rk4_step_small_turn_expr`: the
#: terms its sine and cosine polynomials leave out are then below 1e-17 (tested: within an
#: ulp of libm's).
MAX_STAGE_TURN_RAD = 0.2


def small_turn(delta: ca.SX) -> tuple[ca.SX, ca.SX]:
    """``sin(delta), cos(delta)`` by their Taylor polynomials (to delta^11 and delta^10).

    For ``|delta| <= MAX_STAGE_TURN_RAD`` the first terms left out, ``delta^13 / 13!`` and
    ``delta^12 / 12!``, are below 1.3e-19 and 8.6e-18.
    """
    z = delta * delta
    sine = delta + delta * z * (-1.0 / 6.0 + z * (1.0 / 120.0 + z * (
        -1.0 / 5040.0 + z * (1.0 / 362880.0 + z * (-1.0 / 39916800.0)))))
    cosine = 1.0 + z * (-0.5 + z * (1.0 / 24.0 + z * (-1.0 / 720.0 + z * (
        1.0 / 40320.0 + z * (-1.0 / 3628800.0)))))
    return sine, cosine


def rk4_step_small_turn_expr(q: ca.SX, u: ca.SX, d_stages: tuple[ca.SX, ca.SX, ca.SX],
                             params: ca.SX, h: ca.SX) -> tuple[ca.SX, ca.SX]:
    """:func:`rk4_step_expr` with one sine and cosine, and the stages' heading turns.

    The same RK4 step; the sine and cosine of each later stage's heading
    ``phi + delta`` come from those of ``phi`` by the angle sum, with ``delta`` (the
    stage's turn, ``h/2 w`` and so on) through :func:`small_turn`: one full sine and
    cosine per step instead of four. Valid where every ``|delta|`` is at most
    :data:`MAX_STAGE_TURN_RAD` (a yaw rate of 200 rad/s at 1 ms); the caller checks the
    returned largest turn and takes :func:`rk4_step_expr` where it is larger.

    Returns
    -------
    tuple of casadi.SX
        The state after the step, and the largest ``|delta|`` of its stages [rad].
    """
    d0, dm, d1 = d_stages
    m, inertia, r, b, iw = (params[i] for i in range(5))
    b1, b2 = b1_of(m, inertia, r, b, iw), b2_of(m, inertia, r, b, iw)
    s0, c0 = ca.sin(q[2]), ca.cos(q[2])

    def rates(qs: ca.SX, sine: ca.SX, cosine: ca.SX, d: ca.SX) -> ca.SX:
        return ca.vertcat(qs[3] * cosine, qs[3] * sine, qs[4], b1 * (u[0] + d[0]),
                          b2 * (u[1] + d[1]))

    def turned(delta: ca.SX) -> tuple[ca.SX, ca.SX]:
        sd, cd = small_turn(delta)
        return s0 * cd + c0 * sd, c0 * cd - s0 * sd

    k1 = rates(q, s0, c0, d0)
    turns = [0.5 * h * k1[2]]
    k2 = rates(q + 0.5 * h * k1, *turned(turns[0]), dm)
    turns.append(0.5 * h * k2[2])
    k3 = rates(q + 0.5 * h * k2, *turned(turns[1]), dm)
    turns.append(h * k3[2])
    k4 = rates(q + h * k3, *turned(turns[2]), d1)
    largest = ca.fmax(ca.fmax(ca.fabs(turns[0]), ca.fabs(turns[1])), ca.fabs(turns[2]))
    return q + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4), largest
