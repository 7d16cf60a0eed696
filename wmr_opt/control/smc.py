"""The corrected two-surface sliding-mode law of docs/equations.md §2, built from CasADi.

The commanded velocity field ``p = r_ref' - gamma e`` and its derivatives, ``fp = d|p|/dt``,
the heading ``Psi = atan2(p2, p1)`` and its first two derivatives are CasADi expressions
obtained by symbolic differentiation along the model (:func:`time_derivative`), built
once per variant and cached. Nothing is differentiated by hand or by finite differences.

Corrections to the paper (docs/equations.md §2): the sign of ``u2n`` is ``+``; ``Psi`` is the
four-quadrant ``atan2``; ``M = wrap(Psi - phi)`` in (-pi, pi]; ``s1`` uses the signed
speed ``v``; ``|p|`` is guarded away from 0; the acceleration inside ``Psi''`` is an
explicit choice (``nominal``, ``equivalent`` or ``true``).

From rest to rest (docs/equations.md §6): below ``heading_blend_speed_mps`` the heading
target blends into the reference heading (:mod:`wmr_opt.control.heading`), and once the
reference has stopped with the robot within tolerance the law holds the pose
(:mod:`wmr_opt.control.arrival`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np

from wmr_opt.config import Table, check_fields, key
from wmr_opt.control.arrival import arrival_flags, hold_surfaces, signed_speed_target
from wmr_opt.control.heading import blended_heading, plain_heading
from wmr_opt.control.limits import saturate_expr
from wmr_opt.errors import ConfigError
from wmr_opt.model.angles import wrap_angle
from wmr_opt.model.dynamics import reduced_rhs_expr
from wmr_opt.model.params import RobotParams, UncertaintyBox, b1_of

#: Reference inputs of the law, in order: x_r and y_r with 1st-3rd time derivatives, the
#: reference heading phi_r with its 1st-2nd, and 1 where the law should hold the pose (the
#: reference has stopped, or turns on the spot: :meth:`wmr_opt.trajectory.Trajectory.holds`).
REFERENCE_NAMES = ("xr_m", "xr_d1", "xr_d2", "xr_d3", "yr_m", "yr_d1", "yr_d2", "yr_d3",
                   "phir_rad", "phir_d1", "phir_d2", "ref_stopped")

#: Per-sample controller parameters, in the order the compiled law takes them.
CONTROLLER_PARAM_NAMES = (
    "gamma1", "gamma2", "rho", "eta1", "eta2", "boundary_layer1", "boundary_layer2",
    "wheel_torque_limit_Nm", "d1_max_Nm", "d2_max_Nm", "beta_hat1", "beta_hat2",
    "beta_max1", "beta_max2", "u2n_sign", "p_min_mps", "heading_blend_speed_mps",
    "arrival_position_tol_m", "arrival_heading_tol_rad",
)

#: Outputs of the compiled law, in order.
LAW_OUTPUT_NAMES = ("u1_Nm", "u2_Nm", "tau1_Nm", "tau2_Nm", "s1_mps", "s2_radps",
                    "p_norm_mps", "saturated", "M_rad", "arrived")

#: Short names of :data:`CONTROLLER_PARAM_NAMES` inside :func:`control_law`.
_PARAM_SHORT = ("g1", "g2", "rho", "eta1", "eta2", "phi1", "phi2", "tau_max", "d1max",
                "d2max", "bh1", "bh2", "bm1", "bm2", "u2n_sign", "p_min", "blend", "pos_tol",
                "head_tol")

ACCEL_ESTIMATES = ("nominal", "equivalent", "true")
HEADING_SWITCH = ("corrected", "paper")


@dataclass(frozen=True)
class SMCConfig:
    """Gains and options of the sliding-mode controller: the scenario's ``[controller]``.

    Each field but ``d_max_Nm`` is a config key (see :func:`wmr_opt.config.key`; units,
    bounds and help text are declared with it).

    Parameters
    ----------
    gamma : tuple of float
        gamma1, gamma2 [1/s]: position-error gains of ``p`` (time constant 1/gamma).
    rho : float
        Heading-surface gain [1/s].
    eta : tuple of float
        eta1, eta2 (dimensionless, > 1 for the reaching condition): switching gains.
    boundary_layer : tuple of float
        Phi1 [m/s] and Phi2 [rad/s]; 0 switches with ``sign()``, > 0 with ``sat(s/Phi)``.
    wheel_torque_limit_Nm : float
        Symmetric limit on each wheel torque [N m]; 0 for none.
    accel_estimate : str
        Forward acceleration used inside ``Psi''``: ``"nominal"`` (``u1 / beta_hat1``,
        default), ``"equivalent"`` (``fp``, the sliding value) or ``"true"`` (an ideal
        accelerometer: the plant's ``b1 (u1 + d1)``).
    heading_switch : str
        ``"corrected"`` (``u2n = +eta2 (...) sgn(s2)``, docs/equations.md §2) or ``"paper"``
        (the printed, destabilising minus sign; for comparison only).
    p_min_mps : float
        Guard on ``|p|`` [m/s]: below it, ``p`` is rescaled to this length for ``Psi``,
        ``Psi'``, ``Psi''`` and ``fp``.
    control_period_s : float
        Sampling period of the zero-order-hold controller [s].
    heading_blend_speed_mps : float
        Blend speed [m/s]: below it the heading target blends into ``phi_r``
        (docs/equations.md §6); 0 for none (the law without the blend). Must exceed
        ``p_min_mps`` when > 0.
    arrival_position_tol_m : float
        Position tolerance of the arrival mode [m]; 0 for no arrival mode.
    arrival_heading_tol_rad : float
        Heading tolerance of the arrival mode [rad].
    d_max_Nm : tuple of float
        Disturbance bounds d1max, d2max the law assumes [N m]; not a key of its own: the
        scenario sets it from ``[uncertainty] d_max_Nm``.
    """

    gamma: tuple[float, float] = key((5.0, 5.0), "vector", length=2, scalar_ok=True,
                                     unit="1/s", minimum=0, exclusive=True,
                                     help="position-error gains gamma1, gamma2 of p")
    rho: float = key(7.5, "number", unit="1/s", minimum=0, exclusive=True,
                     help="heading-surface gain")
    eta: tuple[float, float] = key((7.5, 7.5), "vector", length=2, scalar_ok=True, minimum=0,
                                   exclusive=True,
                                   help="switching gains eta1, eta2 (> 1 to reach the surfaces)")
    boundary_layer: tuple[float, float] = key(
        (0.0, 0.0), "vector", length=2, scalar_ok=True, unit="m/s, rad/s", minimum=0,
        help="boundary layer Phi1, Phi2: 0 switches with sign(), > 0 with sat(s/Phi)")
    wheel_torque_limit_Nm: float = key(0.0, "number", unit="N m", minimum=0,
                                       help="symmetric limit on each wheel torque; 0: none")
    accel_estimate: str = key("nominal", "string", choices=ACCEL_ESTIMATES,
                              help="forward acceleration used inside Psi''")
    heading_switch: str = key("corrected", "string", choices=HEADING_SWITCH,
                              help='sign of u2n; "paper" reproduces the misprint')
    p_min_mps: float = key(1e-3, "number", unit="m/s", minimum=0, exclusive=True,
                           help="guard on |p|: below it p is rescaled to this length")
    control_period_s: float = key(0.001, "number", unit="s", minimum=0, exclusive=True,
                                  help="zero-order-hold period of the controller")
    heading_blend_speed_mps: float = key(
        0.02, "number", unit="m/s", minimum=0,
        help="below this |p| the heading target blends into the reference heading; 0: off")
    arrival_position_tol_m: float = key(
        0.002, "number", unit="m", minimum=0,
        help="arrival mode: position tolerance to the stopped reference; 0: off")
    arrival_heading_tol_rad: float = key(
        0.05, "number", unit="rad", minimum=0,
        help="arrival mode: heading tolerance to the stopped reference")
    d_max_Nm: tuple[float, float] = (0.5, 0.5)

    def __post_init__(self) -> None:
        check_fields(self, "controller")
        if 0 < self.heading_blend_speed_mps <= self.p_min_mps:
            raise ConfigError(f"controller.heading_blend_speed_mps: expected 0 or more than "
                              f"controller.p_min_mps = {self.p_min_mps} m/s, got "
                              f"{self.heading_blend_speed_mps}")
        d = Table({"d_max_Nm": self.d_max_Nm}, "uncertainty").vector(
            "d_max_Nm", 2, unit="N m", minimum=0)
        object.__setattr__(self, "d_max_Nm", d)

    def parameter_vector(self, nominal: RobotParams, box: UncertaintyBox) -> np.ndarray:
        """The per-sample parameter vector in :data:`CONTROLLER_PARAM_NAMES` order.

        ``beta_hat`` comes from the nominal model, ``beta_max`` from the corners of the box.
        """
        beta_hat, beta_max = box.controller_bounds(nominal)
        return np.array([
            *self.gamma, self.rho, *self.eta, *self.boundary_layer,
            self.wheel_torque_limit_Nm, *self.d_max_Nm, *beta_hat, *beta_max,
            1.0 if self.heading_switch == "corrected" else -1.0, self.p_min_mps,
            self.heading_blend_speed_mps, self.arrival_position_tol_m,
            self.arrival_heading_tol_rad,
        ])



def time_derivative(expr: ca.SX, q: ca.SX, qdot: ca.SX, ref: ca.SX, ref_dot: ca.SX) -> ca.SX:
    """Total time derivative of ``expr(q, ref)`` along ``q' = qdot``, ``ref' = ref_dot``.

    Symbolic (CasADi ``jtimes``): ``d expr/dt = J_q qdot + J_ref ref_dot``.
    """
    return ca.jtimes(expr, q, qdot) + ca.jtimes(expr, ref, ref_dot)


def _switch(s: ca.SX, width: ca.SX) -> ca.SX:
    """``sign(s)`` for ``width <= 0``, else the boundary layer ``sat(s / width)``."""
    layer = ca.fmin(ca.fmax(s / ca.fmax(width, 1e-300), -1.0), 1.0)
    return ca.if_else(width > 0, layer, ca.sign(s))


def _symbols() -> dict[str, ca.SX]:
    return {"q": ca.SX.sym("q", 5), "ref": ca.SX.sym("ref", len(REFERENCE_NAMES)),
            "cpar": ca.SX.sym("cpar", len(CONTROLLER_PARAM_NAMES)),
            "plant": ca.SX.sym("plant", 5), "d": ca.SX.sym("d", 2)}


def _guidance(q: ca.SX, ref: ca.SX, gamma: tuple[ca.SX, ca.SX], vd: ca.SX, p_min: ca.SX,
              blend_speed: ca.SX | None, blend_always: bool = False) -> dict[str, ca.SX]:
    """p, p', p'', |p|, fp, Psi, Psi', Psi'' as CasADi expressions (docs/equations.md §2).

    ``vd`` is the forward acceleration used where ``p''`` needs the robot's acceleration;
    ``blend_speed`` > 0 blends the heading target into ``phi_r`` at low ``|p|``
    (:mod:`wmr_opt.control.heading`, docs/equations.md §6); None leaves the blend out of
    the expressions altogether (today's law, operation for operation). ``blend_always``
    assumes ``blend_speed > 0`` in every sample and leaves out the unblended heading, which
    the select would discard there (wrong for a sample with the blend off). Also returns
    the time derivative ``vt_dot`` of the arrival mode's signed speed target.
    """
    x, y, phi, v, w = (q[i] for i in range(5))
    xr, xr1, xr2, xr3, yr, yr1, yr2, yr3 = (ref[i] for i in range(8))
    wd = ca.SX.sym("wd")  # never appears: p'' does not depend on the yaw acceleration
    # Kinematic rows of the model (docs/equations.md §1a); the accelerations are the estimates.
    kinematics = reduced_rhs_expr(q, ca.DM.zeros(2), ca.DM.zeros(2), ca.DM.ones(5))[0:3]
    qdot = ca.vertcat(kinematics, vd, wd)
    ref_dot = ca.vertcat(xr1, xr2, xr3, 0.0, yr1, yr2, yr3, 0.0, ref[9], ref[10], 0.0, 0.0)
    p = ca.vertcat(xr1 - gamma[0] * (x - xr), yr1 - gamma[1] * (y - yr))
    pd = time_derivative(p, q, qdot, ref, ref_dot)
    pdd = time_derivative(pd, q, qdot, ref, ref_dot)
    if ca.depends_on(pdd, wd):
        raise AssertionError("p'' must not depend on the yaw acceleration")
    p_norm = ca.norm_2(p)
    # Guard |p| > 0: rescale p to p_min (direction kept; the heading if p = 0 exactly).
    heading_dir = ca.vertcat(ca.cos(phi), ca.sin(phi))
    scale = p_min / ca.fmax(p_norm, 1e-300)
    p_guarded = ca.if_else(p_norm >= p_min, p,
                           ca.if_else(p_norm > 0, p * scale, p_min * heading_dir))
    # Psi and fp as functions of (P, P', P''), differentiated symbolically.
    psi, psid, psidd, fp = plain_heading()(p_guarded, pd, pdd)
    if blend_speed is not None:
        blended = blended_heading()(p_guarded, pd, pdd, ref[8:11], blend_speed, p_min)
        on = blend_speed > 0
        # blend_always: the select stays, its discarded branch a value computed anyway (not
        # a heading): the C compiler then treats the blended heading as with the select
        # of both headings, and rounds it the same, bit for bit (tests/sim).
        unused = (p_guarded[0], pd[0], pdd[0]) if blend_always else (psi, psid, psidd)
        psi, psid, psidd = (ca.if_else(on, b, a) for a, b in zip(unused, blended,
                                                                 strict=True))
    vt_dot = time_derivative(signed_speed_target(q, p), q, qdot, ref, ref_dot)
    return {"p": p, "pd": pd, "pdd": pdd, "p_norm": p_norm, "fp": fp, "psi": psi,
            "psid": psid, "psidd": psidd, "vt_dot": vt_dot}


@cache
def guidance_signals() -> ca.Function:
    """CasADi function of the guidance signals, for inspection and tests.

    Inputs ``q[5]``, ``ref[12]`` (:data:`REFERENCE_NAMES`), ``gamma[2]``, ``vd`` (the
    forward acceleration [m/s^2]), ``p_min`` and ``blend`` (the blend speed [m/s]);
    outputs ``p[2]``, ``pd[2]``, ``pdd[2]``, ``p_norm``, ``fp``, ``psi``, ``psid``,
    ``psidd``.
    """
    q, ref = ca.SX.sym("q", 5), ca.SX.sym("ref", len(REFERENCE_NAMES))
    gamma, vd, p_min = ca.SX.sym("gamma", 2), ca.SX.sym("vd"), ca.SX.sym("p_min")
    blend = ca.SX.sym("blend")
    g = _guidance(q, ref, (gamma[0], gamma[1]), vd, p_min, blend)
    names = ["p", "pd", "pdd", "p_norm", "fp", "psi", "psid", "psidd"]
    return ca.Function("guidance_signals", [q, ref, gamma, vd, p_min, blend],
                       [g[n] for n in names], ["q", "ref", "gamma", "vd", "p_min", "blend"],
                       names)


def _control_terms(fp: ca.SX, h: ca.SX, s1: ca.SX, s2: ca.SX, layers: tuple[ca.SX, ca.SX],
                   c: dict[str, ca.SX]) -> tuple[ca.SX, ca.SX]:
    """``u1, u2`` [N m] of the two surfaces: nominal terms plus switching (§2)."""
    u1 = c["bh1"] * fp - c["eta1"] * (c["d1max"] + c["bm1"] * ca.fabs(fp)) * _switch(
        s1, layers[0])
    u2 = c["bh2"] * h + c["u2n_sign"] * c["eta2"] * (c["d2max"] + c["bm2"] * ca.fabs(h)) * \
        _switch(s2, layers[1])
    return u1, u2


@cache
def control_law(accel_estimate: str = "nominal", blend: bool = True, arrival: bool = True,
                blend_always: bool = False) -> ca.Function:
    """The complete law as one CasADi function, built once per variant.

    ``blend`` and ``arrival`` include the heading blend and the arrival mode
    (docs/equations.md §6; each is then on or off per sample, by its keys). A variant
    without them is today's law operation for operation, so a batch where no sample uses
    them (the simulator's choice) gives bit-identical results. ``blend_always`` (with
    ``blend``) is the variant for a batch where every sample has the blend on
    (``heading_blend_speed_mps > 0``): the unblended heading, which the per-sample select
    would discard, is left out (the same formulas for those samples, fewer operations;
    wrong for a sample with the blend off).

    Inputs: ``q[5]`` (state), ``ref[12]`` (:data:`REFERENCE_NAMES`), ``cpar``
    (:data:`CONTROLLER_PARAM_NAMES`), ``plant[5]`` and ``d[2]`` (the true plant and the
    present disturbance, used only by ``accel_estimate="true"``).
    Outputs: :data:`LAW_OUTPUT_NAMES` — the applied ``u1, u2`` [N m] after the wheel-torque
    limit, the wheel torques, the surfaces, ``|p|``, a saturation flag, ``M`` and the
    arrival flag (1 where the law holds the stopped reference's pose and the robot is within
    the position tolerance; docs/equations.md §6.2: while the law holds the pose, the
    surfaces and ``M`` are the hold mode's).
    """
    if accel_estimate not in ACCEL_ESTIMATES:
        raise ConfigError(f"controller.accel_estimate: expected one of {ACCEL_ESTIMATES}, "
                          f"got {accel_estimate!r}")
    sym = _symbols()
    q, ref, cp, plant, d = sym["q"], sym["ref"], sym["cpar"], sym["plant"], sym["d"]
    c = {name: cp[i] for i, name in enumerate(_PARAM_SHORT)}
    w, phi = q[4], q[2]
    # Speed surface (needs only p'): build with a placeholder acceleration first.
    vd = ca.SX.sym("vd")
    g = _guidance(q, ref, (c["g1"], c["g2"]), vd, c["p_min"], c["blend"] if blend else None,
                  blend and blend_always)
    fp = g["fp"]
    if ca.depends_on(fp, vd):
        raise AssertionError("fp must not depend on the acceleration")
    s1 = q[3] - g["p_norm"]
    u1 = c["bh1"] * fp - c["eta1"] * (c["d1max"] + c["bm1"] * ca.fabs(fp)) * _switch(
        s1, c["phi1"])
    if accel_estimate == "nominal":
        vd_value = u1 / c["bh1"]
    elif accel_estimate == "equivalent":
        vd_value = fp
    else:
        vd_value = b1_of(*(plant[i] for i in range(5))) * (u1 + d[0])
    psi, psid = g["psi"], g["psid"]
    psidd = ca.substitute(g["psidd"], vd, vd_value)
    M = wrap_angle(psi - phi)
    s2 = (psid - w) + c["rho"] * M
    h = psidd + c["rho"] * (psid - w)
    u2 = c["bh2"] * h + c["u2n_sign"] * c["eta2"] * (c["d2max"] + c["bm2"] * ca.fabs(h)) * \
        _switch(s2, c["phi2"])
    arrived = ca.SX(0.0)
    if arrival:  # control/arrival.py: hold the goal pose in tolerance-wide layers
        hold = hold_surfaces(q, g["p"], g["vt_dot"], ref, c["rho"])
        layers = (ca.fmax(c["phi1"], ca.fmin(c["g1"], c["g2"]) * c["pos_tol"]),
                  ca.fmax(c["phi2"], c["rho"] * c["head_tol"]))
        u1a, u2a = _control_terms(hold["fp"], hold["h"], hold["s1"], hold["s2"], layers, c)
        hold_on, arrived = arrival_flags(q, ref, c["pos_tol"], c["head_tol"])
        u1, u2, s1, s2, M = (ca.if_else(hold_on, b, a) for a, b in
                             ((u1, u1a), (u2, u2a), (s1, hold["s1"]), (s2, hold["s2"]),
                              (M, hold["M"])))
    tau_max = c["tau_max"]
    tau1_cmd, tau2_cmd = 0.5 * (u1 + u2), 0.5 * (u1 - u2)
    tau1, tau2 = saturate_expr(tau1_cmd, tau_max), saturate_expr(tau2_cmd, tau_max)
    saturated = ca.if_else(tau_max > 0,
                           ca.fmax(ca.fabs(tau1_cmd), ca.fabs(tau2_cmd)) > tau_max, 0)
    outputs = [tau1 + tau2, tau1 - tau2, tau1, tau2, s1, s2, g["p_norm"], saturated, M,
               arrived]
    name = (f"smc_{accel_estimate}" + ("_blend" if blend else "")
            + ("_always" if blend and blend_always else "") + ("_arrival" if arrival else ""))
    return ca.Function(name, [q, ref, cp, plant, d], outputs,
                       ["q", "ref", "cpar", "plant", "d"], list(LAW_OUTPUT_NAMES))
