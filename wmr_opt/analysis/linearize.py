"""The closed loop in the frame moving with the reference, its steady state and Jacobians.

On a circle or a line the law and the plant are equivariant under rotations and
translations of the plane (for ``gamma1 = gamma2`` on a circle), so the tracking error
written in the reference's path frame obeys time-invariant dynamics (docs/equations.md
§9.1). Its state is ``xi = (e_t, e_n, dphi, v, w)``: the position error along and across
the reference heading [m], the heading error [rad], the speed [m/s] and the yaw rate
[rad/s]. Everything here is a CasADi expression: the path-frame right-hand side, the law
seen from the path frame, the nominal-model predictor over the latency, and their
Jacobians (exact, symbolic).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np

from wmr_opt.analysis.motion import LoopTiming, SteadyMotion
from wmr_opt.control.smc import CONTROLLER_PARAM_NAMES, REFERENCE_NAMES, control_law
from wmr_opt.errors import ConfigError
from wmr_opt.model.dynamics import reduced_rhs_expr
from wmr_opt.model.params import b1_of, b2_of

logger = logging.getLogger(__name__)

#: Names of the path-frame state, in order.
PATH_STATE_NAMES = ("e_t_m", "e_n_m", "dphi_rad", "v_mps", "w_radps")

#: RK4 sub-steps per piece of the predictor (each piece is at most one period long).
PREDICTOR_SUBSTEPS = 8

#: Step of the central differences of the law at the steady state [SI unit of each input].
_FD_STEP = 1e-7

#: Newton iterations allowed for the steady state.
_NEWTON_ITERATIONS = 50


def _rotation(angle: ca.SX) -> ca.SX:
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.vertcat(ca.horzcat(c, -s), ca.horzcat(s, c))


def world_state_expr(xi: ca.SX, ref: ca.SX) -> ca.SX:
    """The world state ``q = (x, y, phi, v, w)`` of the path-frame state ``xi`` at ``ref``.

    Parameters
    ----------
    xi : casadi.SX
        Path-frame state (:data:`PATH_STATE_NAMES`) [m, m, rad, m/s, rad/s].
    ref : casadi.SX
        The law's reference inputs (:data:`~wmr_opt.control.smc.REFERENCE_NAMES`).

    Returns
    -------
    casadi.SX
        ``q`` [m, m, rad, m/s, rad/s].
    """
    pos = ca.vertcat(ref[0], ref[4]) + _rotation(ref[8]) @ xi[0:2]
    return ca.vertcat(pos, ref[8] + xi[2], xi[3], xi[4])


def path_rhs_expr(xi: ca.SX, u: ca.SX, plant: ca.SX, d: ca.SX, ref: ca.SX, omega: ca.SX
                  ) -> ca.SX:
    """``d xi / dt`` of the path-frame state (docs/equations.md §9.1).

    ``e' = R(-phi_r) (v (cos phi, sin phi) - r_ref') - Omega J e``, ``dphi' = w - Omega``,
    ``v' = b1 (u1 + d1)``, ``w' = b2 (u2 + d2)``, with ``J`` the rotation by +90 deg.

    Parameters
    ----------
    xi : casadi.SX
        Path-frame state [m, m, rad, m/s, rad/s].
    u, d : casadi.SX
        Plant input and disturbance [N m].
    plant : casadi.SX
        Plant parameters (:data:`~wmr_opt.model.params.PARAMETER_NAMES`).
    ref : casadi.SX
        Reference inputs at the frame's instant.
    omega : casadi.SX
        The reference's yaw rate Omega [rad/s].
    """
    q = world_state_expr(xi, ref)
    qdot = reduced_rhs_expr(q, u, d, plant)
    rel = qdot[0:2] - ca.vertcat(ref[1], ref[5])
    e_dot = _rotation(-ref[8]) @ rel - omega * ca.vertcat(-xi[1], xi[0])
    return ca.vertcat(e_dot, qdot[2] - omega, qdot[3], qdot[4])


def _rk4(xi: ca.SX, u: ca.SX, plant: ca.SX, d: ca.SX, ref: ca.SX, omega: ca.SX,
         length: ca.SX) -> ca.SX:
    """Integrate the path-frame model over ``length`` [s] with ``u`` held (RK4)."""
    h = length / PREDICTOR_SUBSTEPS
    for _ in range(PREDICTOR_SUBSTEPS):
        k1 = path_rhs_expr(xi, u, plant, d, ref, omega)
        k2 = path_rhs_expr(xi + 0.5 * h * k1, u, plant, d, ref, omega)
        k3 = path_rhs_expr(xi + 0.5 * h * k2, u, plant, d, ref, omega)
        k4 = path_rhs_expr(xi + h * k3, u, plant, d, ref, omega)
        xi = xi + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return xi


@cache
def loop_functions(accel_estimate: str, whole_periods: int, predict: bool) -> ca.Function:
    """The path-frame model and the law (with the predictor) as one CasADi function.

    Inputs: ``xi[5]``, ``u[2]`` (plant input), ``hist[2, d+1]`` (the torques applied over
    ``[t_k, t_k + L]``, oldest first: the first for ``tau``, the others for one period
    each), ``plant[5]``, ``d[2]``, ``ref[12]``, ``omega``, ``cpar``, ``nominal[5]``,
    ``d_pred[2]`` (the disturbance the predictor assumes), ``period``, ``tau`` [s].
    Outputs: ``rhs[5]``, ``u_law[2]``, the Jacobians ``A = d rhs/d xi``, ``B = d rhs/du``,
    ``Kx = d u_law/d xi``, ``Kh = d u_law/d vec(hist)``, and ``law_out`` (the law's
    outputs at the state it sees).
    """
    xi, u = ca.SX.sym("xi", 5), ca.SX.sym("u", 2)
    hist = ca.SX.sym("hist", 2, whole_periods + 1)
    plant, d = ca.SX.sym("plant", 5), ca.SX.sym("d", 2)
    ref, omega = ca.SX.sym("ref", len(REFERENCE_NAMES)), ca.SX.sym("omega")
    cpar = ca.SX.sym("cpar", len(CONTROLLER_PARAM_NAMES))
    nominal, d_pred = ca.SX.sym("nominal", 5), ca.SX.sym("d_pred", 2)
    period, tau = ca.SX.sym("period"), ca.SX.sym("tau")
    seen = xi
    if predict:
        seen = _rk4(seen, hist[:, 0], nominal, d_pred, ref, omega, tau)
        for j in range(1, whole_periods + 1):
            seen = _rk4(seen, hist[:, j], nominal, d_pred, ref, omega, period)
    law = control_law(accel_estimate, True, True)
    law_out = law(world_state_expr(seen, ref), ref, cpar, plant, d)
    u_law = ca.vertcat(law_out[0], law_out[1])
    rhs = path_rhs_expr(xi, u, plant, d, ref, omega)
    hist_vec = ca.vec(hist)
    outs = [rhs, u_law, ca.jacobian(rhs, xi), ca.jacobian(rhs, u), ca.jacobian(u_law, xi),
            ca.jacobian(u_law, hist_vec), ca.vertcat(*law_out)]
    return ca.Function("path_loop", [xi, u, hist, plant, d, ref, omega, cpar, nominal,
                                     d_pred, period, tau], outs,
                       ["xi", "u", "hist", "plant", "d", "ref", "omega", "cpar", "nominal",
                        "d_pred", "period", "tau"],
                       ["rhs", "u_law", "A", "B", "Kx", "Kh", "law_out"])


@dataclass(frozen=True)
class LinearLoop:
    """The closed loop linearised about its steady state, in the path frame.

    Attributes
    ----------
    A : numpy.ndarray
        (5, 5) plant Jacobian d xi'/d xi [1/s and mixed SI].
    B : numpy.ndarray
        (5, 2) plant input Jacobian d xi'/d u [SI per N m].
    K_state : numpy.ndarray
        (2, 5) law Jacobian d u/d xi(t_k) [N m per SI unit of xi].
    K_history : numpy.ndarray
        (2, 2 (d+1)) law Jacobian with respect to the torques applied over the latency
        (oldest first; zero without prediction) [N m / N m].
    steady_state : numpy.ndarray
        (5,) the steady path-frame state xi* [m, m, rad, m/s, rad/s].
    steady_input_Nm : numpy.ndarray
        (2,) the steady torques u* = -d [N m].
    law_outputs : dict of str to float
        The law's outputs (LAW_OUTPUT_NAMES) at the steady state.
    timing : LoopTiming
        The timing the law was built for (it matters only with prediction).
    kink_relative : float
        How much the law's one-sided slopes differ at the steady state (the kinks of
        ``|fp|`` and ``|h|``), relative to the slopes; the analysis uses their mean.
    B_nominal : numpy.ndarray or None
        (5, 2) the nominal model's input Jacobian (the estimate carried between frames).
    """

    A: np.ndarray
    B: np.ndarray
    K_state: np.ndarray
    K_history: np.ndarray
    steady_state: np.ndarray
    steady_input_Nm: np.ndarray
    law_outputs: dict[str, float]
    timing: LoopTiming
    kink_relative: float = 0.0
    B_nominal: np.ndarray | None = None


def check_analysable(cpar: np.ndarray, motion: SteadyMotion) -> None:
    """Refuse a law the linear analysis does not describe.

    Raises
    ------
    ConfigError
        With ``boundary_layer = 0`` (``sign()`` switching: the law is discontinuous at the
        steady state, the linearisation does not exist), or with ``gamma1 != gamma2`` on a
        circle (the error dynamics are then periodic, not time-invariant, in the path
        frame).
    """
    c = dict(zip(CONTROLLER_PARAM_NAMES, np.asarray(cpar, float), strict=True))
    layers = (float(c["boundary_layer1"]), float(c["boundary_layer2"]))
    if min(layers) <= 0:
        raise ConfigError(f"controller.boundary_layer: expected both > 0 for the linear "
                          f"analysis, got {list(layers)} (sign() switching is discontinuous "
                          f"at the steady state, so the loop has no linearisation)")
    if motion.curvature_1pm != 0 and c["gamma1"] != c["gamma2"]:
        raise ConfigError(f"controller.gamma: expected gamma1 = gamma2 on a circle (else the "
                          f"error dynamics are periodic in the path frame), got "
                          f"{[float(c['gamma1']), float(c['gamma2'])]}")


def _steady_state(fun: ca.Function, args: dict, motion: SteadyMotion, width: int
                  ) -> np.ndarray:
    """Newton on (e_t, e_n, dphi, v) with w = Omega and u = -d: e' = 0 and u_law = -d."""
    d = np.asarray(args["d"], float)
    z = np.array([0.0, 0.0, 0.0, motion.speed_mps])
    hist = np.tile(-d[:, None], (1, width))

    def residual(zv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xi = np.array([*zv, motion.yaw_rate_radps])
        out = fun(xi=xi, u=-d, hist=hist, **args)
        a, kx, kh = (np.array(out[n]) for n in ("A", "Kx", "Kh"))
        res = np.concatenate([np.array(out["rhs"]).ravel()[0:2],
                              np.array(out["u_law"]).ravel() + d])
        # u_law depends on the history too, which is held at u = -d (no z dependence).
        jac = np.vstack([a[0:2, 0:4], kx[:, 0:4]])
        del kh
        return res, jac

    for _ in range(_NEWTON_ITERATIONS):
        res, jac = residual(z)
        if np.max(np.abs(res)) < 1e-12:
            break
        step = np.linalg.solve(jac, -res)
        scale = 1.0
        while scale > 1e-4:
            trial = z + scale * step
            if np.linalg.norm(residual(trial)[0]) < np.linalg.norm(res):
                break
            scale *= 0.5
        z = z + scale * step
    res, _ = residual(z)
    if not np.all(np.isfinite(res)) or np.max(np.abs(res)) > 1e-8:
        raise ConfigError(f"analysis: found no steady motion on the reference (residual "
                          f"{np.max(np.abs(res)):.3g}): expected the law to hold the robot "
                          f"on a path concentric with the reference")
    return np.array([*z, motion.yaw_rate_radps])


def linearize_loop(cpar: np.ndarray, motion: SteadyMotion, timing: LoopTiming,
                   plant: np.ndarray, disturbance_Nm: np.ndarray, nominal: np.ndarray,
                   accel_estimate: str = "nominal",
                   predictor_disturbance_Nm: np.ndarray | None = None) -> LinearLoop:
    """Steady state and Jacobians of the sampled loop for one plant.

    Parameters
    ----------
    cpar : numpy.ndarray
        Controller parameters (CONTROLLER_PARAM_NAMES order; ``SMCConfig.parameter_vector``).
    motion : SteadyMotion
        The reference's steady motion.
    timing : LoopTiming
        Update period, latency and whether the law predicts over the latency.
    plant : numpy.ndarray
        (5,) true plant parameters (PARAMETER_NAMES, SI).
    disturbance_Nm : numpy.ndarray
        (2,) constant input disturbance d [N m].
    nominal : numpy.ndarray
        (5,) the nominal model's parameters (used by the predictor).
    accel_estimate : str
        The law's acceleration estimate inside ``Psi''``.
    predictor_disturbance_Nm : numpy.ndarray, optional
        (2,) the disturbance the predictor assumes [N m]; 0 by default.

    Returns
    -------
    LinearLoop
        Jacobians at the steady state (where ``u* = -d`` and the robot turns with the
        reference at ``Omega``): the plant's exact (CasADi), the law's the mean of its
        one-sided slopes (:func:`_law_slopes`).

    Raises
    ------
    ConfigError
        For a law the analysis cannot describe (:func:`check_analysable`), a steady state
        that does not exist, or one where the torque limit or the ``|p|`` guard is active.
    """
    check_analysable(cpar, motion)
    d_count = timing.whole_periods if timing.uses_predictor else 0
    fun = loop_functions(accel_estimate, d_count, timing.uses_predictor)
    d_pred = np.zeros(2) if predictor_disturbance_Nm is None else predictor_disturbance_Nm
    args = {"plant": np.asarray(plant, float), "d": np.asarray(disturbance_Nm, float),
            "ref": motion.reference_vector(), "omega": motion.yaw_rate_radps,
            "cpar": np.asarray(cpar, float), "nominal": np.asarray(nominal, float),
            "d_pred": np.asarray(d_pred, float), "period": timing.period_s,
            "tau": timing.fraction_s}
    xi = _steady_state(fun, args, motion, d_count + 1)
    d = args["d"]
    hist = np.tile(-d[:, None], (1, d_count + 1))
    out = fun(xi=xi, u=-d, hist=hist, **args)
    from wmr_opt.control.smc import LAW_OUTPUT_NAMES

    law = dict(zip(LAW_OUTPUT_NAMES, np.array(out["law_out"]).ravel().tolist(), strict=True))
    _check_smooth(law, dict(zip(CONTROLLER_PARAM_NAMES, args["cpar"], strict=True)))
    kx, kh, kink = _law_slopes(fun, xi, hist, args)
    if not timing.uses_predictor:
        kh = np.zeros((2, 2 * (d_count + 1)))
    nom = args["nominal"]
    b_nominal = np.zeros((5, 2))
    b_nominal[3, 0], b_nominal[4, 1] = b1_of(*nom), b2_of(*nom)
    return LinearLoop(A=np.array(out["A"]), B=np.array(out["B"]), K_state=kx, K_history=kh,
                      steady_state=xi, steady_input_Nm=-d, law_outputs=law, timing=timing,
                      kink_relative=kink, B_nominal=b_nominal)


def _law_slopes(fun: ca.Function, xi: np.ndarray, hist: np.ndarray, args: dict
                ) -> tuple[np.ndarray, np.ndarray, float]:
    """The law's slopes at the steady state: the mean of the one-sided derivatives.

    The terms ``beta_max |fp|`` and ``beta_max |h|`` have a kink at the steady state
    (``fp = h = 0`` there), so the law has two one-sided derivatives along some directions.
    Their mean, from central differences, is the describing-function gain (the first
    harmonic of ``|x|`` is zero); elsewhere it equals the exact Jacobian to O(step^2).

    Returns
    -------
    K_state, K_history : numpy.ndarray
        (2, 5) and (2, hist.size) [N m per unit].
    kink_relative : float
        Largest difference of the one-sided slopes relative to the slope's row norm.
    """
    u0 = np.array(fun(xi=xi, u=-args["d"], hist=hist, **args)["u_law"]).ravel()

    def law_at(x: np.ndarray, h: np.ndarray) -> np.ndarray:
        return np.array(fun(xi=x, u=-args["d"], hist=h, **args)["u_law"]).ravel()

    plus, minus = [], []
    for i in range(xi.size + hist.size):
        step = _FD_STEP
        if i < xi.size:
            e = np.zeros(xi.size)
            e[i] = step
            up, down = law_at(xi + e, hist), law_at(xi - e, hist)
        else:
            e = np.zeros(hist.size)
            e[i - xi.size] = step
            eh = e.reshape(hist.shape, order="F")
            up, down = law_at(xi, hist + eh), law_at(xi, hist - eh)
        plus.append((up - u0) / step)
        minus.append((u0 - down) / step)
    plus_a, minus_a = np.array(plus).T, np.array(minus).T
    slopes = 0.5 * (plus_a + minus_a)
    scale = np.maximum(np.linalg.norm(slopes, axis=1, keepdims=True), 1e-300)
    kink = float(np.max(np.abs(plus_a - minus_a) / scale))
    return slopes[:, :xi.size], slopes[:, xi.size:], kink


def _check_smooth(law: dict[str, float], c: dict[str, float]) -> None:
    """The law must be smooth at the steady state: no torque limit active, |p| > p_min."""
    if law["saturated"] > 0.5:
        raise ConfigError(f"controller.wheel_torque_limit_Nm: the wheel torques "
                          f"({law['tau1_Nm']:.3g}, {law['tau2_Nm']:.3g}) N m are at the limit "
                          f"in steady motion: expected a limit above them")
    if law["p_norm_mps"] <= c["p_min_mps"]:
        raise ConfigError(f"controller.p_min_mps: |p| = {law['p_norm_mps']:.3g} m/s is at the "
                          f"guard in steady motion: expected a faster reference")
    for s, phi, name in ((law["s1_mps"], c["boundary_layer1"], "s1"),
                         (law["s2_radps"], c["boundary_layer2"], "s2")):
        if abs(s) >= phi:
            raise ConfigError(f"controller.boundary_layer: {name} = {s:.3g} is outside its "
                              f"boundary layer {phi:.3g} in steady motion: expected the "
                              f"switching gains to cover the disturbance")
