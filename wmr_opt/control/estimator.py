"""``[estimator]``: the state the law sees, from camera frames and wheel encoders.

Three estimators (docs/camera_loop.md):

``"ideal"``
    The true state at each frame's exposure, delayed by the latency: for analysis.
``"differentiate"``
    The camera pose, with speed and yaw rate from finite differences of the last two
    received poses: the naive baseline.
``"ekf"``
    An extended Kalman filter on ``z = (x, y, phi, v, w)``: its mean moves with the
    nominal model and the torques sent every control period; every ``ekf_period_s`` its
    covariance is propagated and it corrects with the wheel-encoder speeds over that period;
    and with each camera pose: the standard odometry + absolute-pose fusion.

With ``predict = true`` the estimate is carried over the latency to the time the torque
is applied: the frame's estimate is propagated with the nominal model and the torques
already sent; the EKF fuses each frame at its exposure time through a clone of its state
kept since, with the encoder updates between (stochastic cloning). Without it the
estimate describes the exposure time (``"ideal"``, ``"differentiate"``; the law then
takes the reference at that time) or, for the EKF, a late frame is fused as if it were
current.

The filter's steps are CasADi functions here; the simulator's C kernel is generated from
them (:mod:`wmr_opt.sim.kernel`). The covariance ``P`` is carried as its 15 upper-triangle
entries, row by row (:data:`P_INDEX`).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from functools import cache

import casadi as ca

from wmr_opt.config import check_fields, key
from wmr_opt.model.angles import wrap_angle


class EstimatorKind(enum.IntEnum):
    """The estimators, by the code the simulator's kernels take (docs/camera_loop.md §2)."""

    IDEAL = 0
    DIFFERENTIATE = 1
    EKF = 2


#: Estimator kinds, as ``[estimator].kind`` names them (:class:`EstimatorKind`, in order).
ESTIMATOR_KINDS = tuple(kind.name.lower() for kind in EstimatorKind)
#: ``(row, column)`` of each stored covariance entry (upper triangle, row by row).
P_INDEX = tuple((i, j) for i in range(5) for j in range(i, 5))
N_P = len(P_INDEX)


@dataclass(frozen=True)
class EstimatorConfig:
    """``[estimator]``: which estimator the law sees, and its noise parameters.

    Parameters
    ----------
    kind : str
        One of :data:`ESTIMATOR_KINDS`.
    predict : bool
        Carry the estimate over the latency to the time the torque is applied.
    accel_noise_mps2 : float
        EKF: process noise on the forward acceleration, spectral density sqrt [m/s^2/sqrt(Hz)].
    yaw_accel_noise_radps2 : float
        EKF: process noise on the yaw acceleration [rad/s^2/sqrt(Hz)].
    camera_position_std_mm : float
        EKF: the position noise it assumes [mm]; 0: the measurement model's (its RMS over
        the workspace for a calibration noise map).
    camera_heading_std_deg : float
        EKF: the heading noise it assumes [deg]; 0: the measurement model's.
    initial_speed_std_mps : float
        EKF: prior standard deviation of v at the first frame [m/s].
    initial_yaw_rate_std_radps : float
        EKF: prior standard deviation of w at the first frame [rad/s].
    ekf_period_s : float
        EKF: period of its covariance step and encoder update [s], rounded to a whole
        number of control periods; the mean moves with the nominal model every control
        period. Speeds from counts over a longer period are less quantised.
    """

    kind: str = key("ideal", "string", choices=ESTIMATOR_KINDS,
                    help="state the law sees: the true delayed state, finite differences "
                         "of camera poses, or an EKF with wheel encoders")
    predict: bool = key(False, "boolean",
                        help="carry the estimate over the latency with the nominal model "
                             "and the torques sent")
    accel_noise_mps2: float = key(0.5, "number", unit="m/s^2/sqrt(Hz)", minimum=0,
                                  exclusive=True, help="EKF process noise on dv/dt")
    yaw_accel_noise_radps2: float = key(2.0, "number", unit="rad/s^2/sqrt(Hz)", minimum=0,
                                        exclusive=True, help="EKF process noise on dw/dt")
    camera_position_std_mm: float = key(0.0, "number", unit="mm", minimum=0,
                                        help="EKF camera position noise; 0: the "
                                             "measurement model's")
    camera_heading_std_deg: float = key(0.0, "number", unit="deg", minimum=0,
                                        help="EKF camera heading noise; 0: the "
                                             "measurement model's")
    initial_speed_std_mps: float = key(0.2, "number", unit="m/s", minimum=0, exclusive=True,
                                       help="EKF prior std of v at the first frame")
    initial_yaw_rate_std_radps: float = key(1.0, "number", unit="rad/s", minimum=0,
                                            exclusive=True,
                                            help="EKF prior std of w at the first frame")
    ekf_period_s: float = key(0.005, "number", unit="s", minimum=0, exclusive=True,
                              help="EKF covariance and encoder update period (rounded to "
                                   "the control period; the mean moves every period)")

    def __post_init__(self) -> None:
        check_fields(self, "estimator")

    @property
    def code(self) -> EstimatorKind:
        """The kind as the kernels take it (its index in :data:`ESTIMATOR_KINDS`)."""
        return EstimatorKind[self.kind.upper()]


def _full(p: ca.SX) -> ca.SX:
    """The symmetric 5 x 5 matrix of the 15 stored entries."""
    m = ca.SX.zeros(5, 5)
    for k, (i, j) in enumerate(P_INDEX):
        m[i, j] = p[k]
        m[j, i] = p[k]
    return m


def _packed(m: ca.SX) -> ca.SX:
    """The 15 stored entries of a symmetric matrix (averaged, so it stays symmetric)."""
    return ca.vertcat(*[0.5 * (m[i, j] + m[j, i]) for i, j in P_INDEX])


def _upper(m: ca.SX) -> ca.SX:
    """The 15 stored entries of a matrix known to be symmetric (its upper triangle only)."""
    return ca.vertcat(*[m[i, j] for i, j in P_INDEX])


def _inv_sym(s: ca.SX) -> ca.SX:
    """The inverse of a symmetric 2 x 2 or 3 x 3 matrix, by its adjugate."""
    if s.shape == (2, 2):
        a, b, d = s[0, 0], s[0, 1], s[1, 1]
        r = 1.0 / (a * d - b * b)
        return ca.vertcat(ca.horzcat(d * r, -b * r), ca.horzcat(-b * r, a * r))
    a, b, c, d, e, f = s[0, 0], s[0, 1], s[0, 2], s[1, 1], s[1, 2], s[2, 2]
    ca_, cb, cc = d * f - e * e, c * e - b * f, b * e - c * d
    cd, ce, cf = a * f - c * c, b * c - a * e, a * d - b * b
    r = 1.0 / (a * ca_ + b * cb + c * cc)
    return ca.vertcat(ca.horzcat(ca_ * r, cb * r, cc * r), ca.horzcat(cb * r, cd * r, ce * r),
                      ca.horzcat(cc * r, ce * r, cf * r))


def nominal_rhs(z: ca.SX, u: ca.SX, beta_hat: ca.SX) -> ca.SX:
    """The nominal model ``dz/dt`` (reduced dynamics, no disturbance) [SI].

    ``beta_hat = (1/b1, 1/b2)`` of the nominal model, as the law's parameters carry them
    (:meth:`wmr_opt.model.params.UncertaintyBox.controller_bounds`).
    """
    phi, v, w = z[2], z[3], z[4]
    return ca.vertcat(v * ca.cos(phi), v * ca.sin(phi), w, u[0] / beta_hat[0],
                      u[1] / beta_hat[1])


def _midpoint(z: ca.SX, u: ca.SX, beta_hat: ca.SX, h: ca.SX) -> ca.SX:
    """One midpoint (RK2) step of the nominal model with the torque held.

    The accelerations are constant over the step, so ``v`` and ``w`` are exact and the
    position moves along the midpoint heading: the local error is O(h^3) (about 1e-12 m
    at 1 ms and 0.1 m/s), with one sine and one cosine where RK4 takes four of each.
    """
    f = nominal_rhs(z, u, beta_hat)
    v_mid, w_mid = z[3] + 0.5 * h * f[3], z[4] + 0.5 * h * f[4]
    phi_mid = z[2] + 0.5 * h * w_mid
    return ca.vertcat(z[0] + h * v_mid * ca.cos(phi_mid), z[1] + h * v_mid * ca.sin(phi_mid),
                      z[2] + h * w_mid, z[3] + h * f[3], z[4] + h * f[4])


@cache
def nominal_step() -> ca.Function:
    """One midpoint step of the nominal model: ``z+ = S(z[5], u[2], beta_hat[2], h)``.

    ``u = (u1, u2) = (tau1 + tau2, tau1 - tau2)`` [N m] held over the step ``h`` [s];
    ``beta_hat = (1/b1, 1/b2)`` of the nominal model.
    """
    z, u, bh, h = ca.SX.sym("z", 5), ca.SX.sym("u", 2), ca.SX.sym("bh", 2), ca.SX.sym("h")
    return ca.Function("nominal_step", [z, u, bh, h], [_midpoint(z, u, bh, h)])


#: ``(row, column)`` of the entries of ``A - I`` that are not zero, for ``A`` the Jacobian of
#: a step of the nominal model or a product of such (``w`` drives ``phi``, which with ``v``
#: drives the position): the stored transition ``m`` of the covariance step.
A_ENTRIES = ((0, 2), (0, 3), (1, 2), (1, 3), (2, 4), (0, 4), (1, 4))


def _from_entries(m: ca.SX) -> ca.SX:
    a = ca.SX.eye(5)
    for (i, j), v in zip(A_ENTRIES, ca.vertsplit(m), strict=True):
        a[i, j] = v
    return a


@cache
def ekf_mean_step() -> ca.Function:
    """The EKF's mean one control period on, and the transition since its covariance step.

    ``(z+[5], m+[7]) = M(z[5], m[7], u[2], beta_hat[2], h)``: ``z+`` by
    :func:`nominal_step`; ``m`` the entries :data:`A_ENTRIES` of ``A - I``, ``A`` the
    product of the steps' Jacobians since the last covariance step (``m = 0`` right after
    it): ``A+ = (d z+ / d z) A``. The covariance step carries ``P`` with this ``A``, the
    linearisation of the very steps the mean took, so a correction carried by ``A`` (the
    clones of frames in flight) moves as the mean would have moved it.
    """
    z, m, u, bh, h = (ca.SX.sym("z", 5), ca.SX.sym("m", len(A_ENTRIES)), ca.SX.sym("u", 2),
                      ca.SX.sym("bh", 2), ca.SX.sym("h"))
    z_new = _midpoint(z, u, bh, h)
    a_new = ca.jacobian(z_new, z) @ _from_entries(m)
    return ca.Function("ekf_mean_step", [z, m, u, bh, h],
                       [z_new, ca.vertcat(*[a_new[i, j] for i, j in A_ENTRIES])])


@cache
def ekf_covariance_step() -> ca.Function:
    """EKF covariance time update over one filter period ``h``.

    ``P+ = F(m[7], P[15], noise[2], h) = A P A^T + Q`` with ``A`` the transition of the
    mean's steps over the period (:func:`ekf_mean_step`, ``m`` its entries
    :data:`A_ENTRIES` of ``A - I``) and ``Q = diag(0, 0, 0, qa^2 h, qw^2 h)``,
    ``noise = (qa, qw)`` (:attr:`EstimatorConfig.accel_noise_mps2`,
    ``yaw_accel_noise_radps2``). The mean moves every control period; the covariance and
    the encoder update every :attr:`EstimatorConfig.ekf_period_s`.
    """
    m, p = ca.SX.sym("m", len(A_ENTRIES)), ca.SX.sym("P", N_P)
    noise, h = ca.SX.sym("noise", 2), ca.SX.sym("h")
    a = _from_entries(m)
    q = ca.diag(ca.vertcat(0, 0, 0, noise[0] ** 2 * h, noise[1] ** 2 * h))
    return ca.Function("ekf_covariance_step", [m, p, noise, h],
                       [_upper(a @ _full(p) @ a.T + q)])


@cache
def ekf_covariance_step_euler() -> ca.Function:
    """EKF covariance time update over one filter period ``h``, Euler transition.

    ``P+ = F(z[5], P[15], noise[2], h) = A P A^T + Q`` with ``A = I + h df/dz`` at ``z``
    (the nominal model; its Jacobian does not depend on the torques) and ``Q`` as in
    :func:`ekf_covariance_step`. The EKF without prediction keeps this step: a late frame
    is fused there as if current, and the more exact transition of
    :func:`ekf_covariance_step` couples the yaw rate more strongly to the position, which
    turns that mismodelled delay into a yaw-rate error (docs/camera_loop.md).
    """
    z, p = ca.SX.sym("z", 5), ca.SX.sym("P", N_P)
    noise, h = ca.SX.sym("noise", 2), ca.SX.sym("h")
    a = ca.SX.eye(5) + h * ca.jacobian(nominal_rhs(z, ca.SX.zeros(2), ca.DM.ones(2)), z)
    q = ca.diag(ca.vertcat(0, 0, 0, noise[0] ** 2 * h, noise[1] ** 2 * h))
    return ca.Function("ekf_covariance_step_euler", [z, p, noise, h],
                       [_packed(a @ _full(p) @ a.T + q)])


def _update(z: ca.SX, p: ca.SX, rows: tuple[int, ...], innovation: ca.SX, r: ca.SX,
            gate: ca.SX, averaged: bool = False) -> tuple[ca.SX, ca.SX]:
    """Kalman measurement update of the states ``rows`` (measured directly).

    ``K = P H^T S^-1``, ``z+ = z + K innovation``, ``P+ = P - K (P H^T)^T`` (its upper
    triangle only: the product is symmetric). With ``averaged`` the form of earlier
    versions: ``S^-1`` by CasADi's general inverse and ``P+ = P - K H P`` averaged with its
    transpose (the EKF without prediction keeps it, see :func:`ekf_encoder_update`).
    """
    pf = _full(p)
    if averaged:
        h = ca.SX.zeros(len(rows), 5)
        for k, j in enumerate(rows):
            h[k, j] = 1.0
        gain = pf @ h.T @ ca.inv(h @ pf @ h.T + r)
        return z + gate * (gain @ innovation), _packed(pf - gate * (gain @ h @ pf))
    ph = pf[:, list(rows)]
    gain = ph @ _inv_sym(ph[list(rows), :] + r)
    z_new = z + gate * (gain @ innovation)
    p_new = ca.vertcat(*[pf[i, j] - gate * ca.dot(gain[i, :], ph[j, :]) for i, j in P_INDEX])
    return z_new, p_new


@cache
def ekf_encoder_update(averaged: bool = False) -> ca.Function:
    """EKF update with the wheel-encoder speeds of the last filter period.

    ``(z+, P+) = E(z[5], P[15], meas[2], var[2], gate)``: ``meas`` the measured ``v, w``
    [m/s, rad/s] (count increments over the period), ``var`` their variances
    (quantisation, :func:`encoder_speed_variances`), ``gate`` 1 to apply, 0 to skip.
    ``averaged``: the arithmetic of earlier versions (:func:`_update`), which the EKF
    without prediction keeps so that its results stay those of before the clones: that
    loop is fragile with a latency (a late frame fused as current), and a different
    rounding alone moves its worst case.
    """
    z, p, meas = ca.SX.sym("z", 5), ca.SX.sym("P", N_P), ca.SX.sym("meas", 2)
    var, gate = ca.SX.sym("var", 2), ca.SX.sym("gate")
    innovation = meas - z[3:5]
    z_new, p_new = _update(z, p, (3, 4), innovation, ca.diag(var), gate, averaged)
    return ca.Function("ekf_encoder_update", [z, p, meas, var, gate], [z_new, p_new])


@cache
def ekf_camera_update(averaged: bool = False) -> ca.Function:
    """EKF update with one camera pose.

    ``(z+, P+) = C(z[5], P[15], pose[3], rpos[3], rhead, gate)``: ``pose`` the measured
    ``x, y, phi``; ``rpos`` the position covariance ``xx, xy, yy`` [m^2]; ``rhead`` the
    heading variance [rad^2]; the heading innovation is wrapped to (-pi, pi].
    ``averaged`` as in :func:`ekf_encoder_update`.
    """
    z, p, pose = ca.SX.sym("z", 5), ca.SX.sym("P", N_P), ca.SX.sym("pose", 3)
    rpos, rhead, gate = ca.SX.sym("rpos", 3), ca.SX.sym("rhead"), ca.SX.sym("gate")
    innovation = ca.vertcat(pose[0] - z[0], pose[1] - z[1], wrap_angle(pose[2] - z[2]))
    r = ca.SX.zeros(3, 3)
    r[0, 0], r[0, 1], r[1, 0], r[1, 1], r[2, 2] = rpos[0], rpos[1], rpos[1], rpos[2], rhead
    z_new, p_new = _update(z, p, (0, 1, 2), innovation, r, gate, averaged)
    return ca.Function("ekf_camera_update", [z, p, pose, rpos, rhead, gate], [z_new, p_new])


# Stochastic cloning (docs/camera_loop.md, "Prediction over the latency"): a frame in
# flight keeps a clone ``c = (x, y, phi)`` of the filter's pose at its exposure, the clone's
# covariance ``Pe`` (3 x 3, 6 stored entries, :data:`P3_INDEX`), its cross-covariance with
# the running state ``C = Cov(z, c)`` (5 x 3, row-major) and, with every later frame in
# flight, ``D = Cov(c_f, c_g)`` (3 x 3, row-major). Every filter period the clones follow
# the running filter's covariance step and encoder update; at the frame's arrival the
# running state is corrected with the clone's innovation and the later clones with it.

#: ``(row, column)`` of each stored entry of a clone's 3 x 3 covariance.
P3_INDEX = tuple((i, j) for i in range(3) for j in range(i, 3))


def _sym(p: ca.SX, n: int) -> ca.SX:
    m = ca.SX.zeros(n, n)
    entries = [(r, c) for r in range(n) for c in range(r, n)]
    for k, (i, j) in enumerate(entries):
        m[i, j] = p[k]
        m[j, i] = p[k]
    return m


def _pack(m: ca.SX, n: int) -> ca.SX:
    return ca.vertcat(*[0.5 * (m[i, j] + m[j, i]) for i in range(n) for j in range(i, n)])


def _rows(v: ca.SX, rows: int, cols: int) -> ca.SX:
    """A row-major ``rows x cols`` matrix of a vector."""
    return ca.reshape(v, cols, rows).T


def _flat(m: ca.SX) -> ca.SX:
    return ca.reshape(m.T, m.numel(), 1)


@cache
def ekf_encoder_terms() -> ca.Function:
    """What the clones take from one encoder update of the running filter.

    ``(K[10], Sinv[3], nu[2]) = T(z[5], P[15], meas[2], var[2], gate)`` at the filter's
    mean ``z`` and covariance ``P`` after its covariance step: ``K`` the encoder gain
    (5 x 2, row-major, times ``gate``), ``Sinv`` the inverse innovation covariance (2 x 2
    packed, times ``gate``), ``nu`` the innovation ``meas - (v, w)``.
    """
    z, p, meas = ca.SX.sym("z", 5), ca.SX.sym("P", N_P), ca.SX.sym("meas", 2)
    var, gate = ca.SX.sym("var", 2), ca.SX.sym("gate")
    pf = _full(p)
    sinv = _inv_sym(pf[3:5, 3:5] + ca.diag(var))
    gain = pf[:, 3:5] @ sinv
    return ca.Function("ekf_encoder_terms", [z, p, meas, var, gate],
                       [gate * _flat(gain), gate * _pack(sinv, 2), meas - z[3:5]])


@cache
def clone_encoder_step() -> ca.Function:
    """A clone through the running filter's covariance step and encoder update.

    ``(C+[15], c+[3], Pe+[6]) = S(C[15], c[3], Pe[6], a[7], K[10], Sinv[3], nu[2])``
    (``a`` the covariance step's transition, :func:`ekf_covariance_step`; the rest
    :func:`ekf_encoder_terms`): ``C+ = (I - K H_e) A C``, and with ``E = H_e C``
    (rows v, w of ``C``), ``c+ = c + E^T Sinv nu``, ``Pe+ = Pe - E^T Sinv E``.
    """
    cc, c, pe = ca.SX.sym("C", 15), ca.SX.sym("c", 3), ca.SX.sym("Pe", 6)
    a, k, sinv, nu = (ca.SX.sym("a", len(A_ENTRIES)), ca.SX.sym("K", 10),
                      ca.SX.sym("Sinv", 3), ca.SX.sym("nu", 2))
    cm = _rows(cc, 5, 3)
    am = _from_entries(a)
    e = cm[3:5, :]
    g = _sym(sinv, 2) @ e
    c_new = (am @ cm) - _rows(k, 5, 2) @ e
    pe_new = ca.vertcat(*[pe[n] - ca.dot(e[:, i], g[:, j]) for n, (i, j) in enumerate(P3_INDEX)])
    return ca.Function("clone_encoder_step", [cc, c, pe, a, k, sinv, nu],
                       [_flat(c_new), c + g.T @ nu, pe_new])


@cache
def clone_encoder_pair() -> ca.Function:
    """``D+ = D - E_f^T Sinv E_g``: two clones' covariance through an encoder update.

    ``D+[9] = P(D[9], C_f[15], C_g[15], Sinv[3])``, ``E = H_e C`` before the update.
    """
    d, cf, cg, sinv = (ca.SX.sym("D", 9), ca.SX.sym("Cf", 15), ca.SX.sym("Cg", 15),
                       ca.SX.sym("Sinv", 3))
    ef, eg = _rows(cf, 5, 3)[3:5, :], _rows(cg, 5, 3)[3:5, :]
    return ca.Function("clone_encoder_pair", [d, cf, cg, sinv],
                       [_flat(_rows(d, 3, 3) - ef.T @ _sym(sinv, 2) @ eg)])


@cache
def clone_camera_update() -> ca.Function:
    """The running filter corrected with a frame fused at its exposure, through its clone.

    ``(z+[5], P+[15], Kz[15], Sinv[6], nu[3]) = U(z, P, C, c, Pe, pose[3], rpos[3], rhead,
    m[7])``: ``nu = pose - c`` (heading wrapped to (-pi, pi]), ``S = Pe + R``,
    ``Kz = C S^-1``, ``P+ = P - Kz C^T``; ``P`` and ``C`` describe the state at the last
    covariance step, so the mean now moves by ``A Kz nu``, ``A`` the transition since
    (``m``, :func:`ekf_mean_step`). ``Kz``, ``S^-1`` (packed) and ``nu`` are what the
    later clones take (:func:`clone_camera_later`).
    """
    z, p, cc = ca.SX.sym("z", 5), ca.SX.sym("P", N_P), ca.SX.sym("C", 15)
    c, pe, pose = ca.SX.sym("c", 3), ca.SX.sym("Pe", 6), ca.SX.sym("pose", 3)
    rpos, rhead, m = ca.SX.sym("rpos", 3), ca.SX.sym("rhead"), ca.SX.sym("m", len(A_ENTRIES))
    nu = ca.vertcat(pose[0] - c[0], pose[1] - c[1], wrap_angle(pose[2] - c[2]))
    r = ca.SX.zeros(3, 3)
    r[0, 0], r[0, 1], r[1, 0], r[1, 1], r[2, 2] = rpos[0], rpos[1], rpos[1], rpos[2], rhead
    sinv = _inv_sym(_sym(pe, 3) + r)
    cm = _rows(cc, 5, 3)
    kz = cm @ sinv
    pf = _full(p)
    p_new = ca.vertcat(*[pf[i, j] - ca.dot(kz[i, :], cm[j, :]) for i, j in P_INDEX])
    return ca.Function("clone_camera_update", [z, p, cc, c, pe, pose, rpos, rhead, m],
                       [z + _from_entries(m) @ (kz @ nu), p_new, _flat(kz), _pack(sinv, 3),
                        nu])


@cache
def clone_take() -> ca.Function:
    """A new clone's covariances: ``(Pe[6], C[15]) = T(P[15], m[7])``.

    The clone is the pose now, ``c = H A z0`` with ``z0`` the state at the last covariance
    step (covariance ``P``) and ``A`` the transition since (``m``): ``C = Cov(z0, c) =
    P (H A)^T``, ``Pe = H A P (H A)^T``.
    """
    p, m = ca.SX.sym("P", N_P), ca.SX.sym("m", len(A_ENTRIES))
    ha = _from_entries(m)[0:3, :]
    cm = _full(p) @ ha.T
    pe = ha @ cm
    return ca.Function("clone_take", [p, m],
                       [ca.vertcat(*[pe[i, j] for i, j in P3_INDEX]), _flat(cm)])


@cache
def clone_take_pair() -> ca.Function:
    """``D = Cov(c_f, c_new) = (H A C_f)^T`` of a frame in flight and a new clone.

    ``D[9] = T(C_f[15], m[7])``, ``m`` the transition since the last covariance step.
    """
    cf, m = ca.SX.sym("Cf", 15), ca.SX.sym("m", len(A_ENTRIES))
    return ca.Function("clone_take_pair", [cf, m],
                       [_flat((_from_entries(m)[0:3, :] @ _rows(cf, 5, 3)).T)])


@cache
def clone_camera_later() -> ca.Function:
    """A later clone corrected with an arriving frame.

    ``(c+, Pe+, C+) = L(c, Pe, C, D, Kz, Sinv, nu)``, ``D = Cov(c_f, c_g)``:
    ``c+ = c + D^T Sinv nu``, ``Pe+ = Pe - D^T Sinv D``, ``C+ = C - Kz D``.
    """
    c, pe, cc, d = ca.SX.sym("c", 3), ca.SX.sym("Pe", 6), ca.SX.sym("C", 15), ca.SX.sym("D", 9)
    kz, sinv, nu = ca.SX.sym("Kz", 15), ca.SX.sym("Sinv", 6), ca.SX.sym("nu", 3)
    dm = _rows(d, 3, 3)
    g = _sym(sinv, 3) @ dm
    pe_new = ca.vertcat(*[pe[n] - ca.dot(dm[:, i], g[:, j])
                          for n, (i, j) in enumerate(P3_INDEX)])
    return ca.Function("clone_camera_later", [c, pe, cc, d, kz, sinv, nu],
                       [c + g.T @ nu, pe_new, _flat(_rows(cc, 5, 3) - _rows(kz, 5, 3) @ dm)])


@cache
def clone_camera_pair() -> ca.Function:
    """Two later clones' covariance after a frame: ``D_gh+ = D_gh - D_fg^T Sinv D_fh``."""
    dgh, dfg, dfh, sinv = (ca.SX.sym("Dgh", 9), ca.SX.sym("Dfg", 9), ca.SX.sym("Dfh", 9),
                           ca.SX.sym("Sinv", 6))
    return ca.Function("clone_camera_pair", [dgh, dfg, dfh, sinv],
                       [_flat(_rows(dgh, 3, 3)
                              - _rows(dfg, 3, 3).T @ _sym(sinv, 3) @ _rows(dfh, 3, 3))])


@cache
def ekf_initial() -> ca.Function:
    """The EKF's state and covariance at its first camera pose.

    ``(z, P) = I(pose[3], rpos[3], rhead, prior[2])``: ``v = w = 0`` with standard
    deviations ``prior`` [m/s, rad/s].
    """
    pose, rpos, rhead, prior = (ca.SX.sym("pose", 3), ca.SX.sym("rpos", 3),
                                ca.SX.sym("rhead"), ca.SX.sym("prior", 2))
    z = ca.vertcat(pose, 0.0, 0.0)
    p = ca.SX.zeros(5, 5)
    p[0, 0], p[0, 1], p[1, 0], p[1, 1], p[2, 2] = rpos[0], rpos[1], rpos[1], rpos[2], rhead
    p[3, 3], p[4, 4] = prior[0] ** 2, prior[1] ** 2
    return ca.Function("ekf_initial", [pose, rpos, rhead, prior], [z, _packed(p)])


@cache
def differentiated_state() -> ca.Function:
    """The finite-difference estimate from two received camera poses.

    ``z = D(pose[3], previous[3], dt, has_previous)``: position and heading of ``pose``;
    ``v`` the displacement along the mean heading over ``dt`` [s], ``w`` the wrapped
    heading change over ``dt``; both 0 without a previous pose.
    """
    pose, prev, dt, has = (ca.SX.sym("pose", 3), ca.SX.sym("prev", 3), ca.SX.sym("dt"),
                           ca.SX.sym("has"))
    dphi = wrap_angle(pose[2] - prev[2])
    mid = prev[2] + 0.5 * dphi
    inv = has / ca.fmax(dt, 1e-9)
    v = ((pose[0] - prev[0]) * ca.cos(mid) + (pose[1] - prev[1]) * ca.sin(mid)) * inv
    return ca.Function("differentiated_state", [pose, prev, dt, has],
                       [ca.vertcat(pose, v, dphi * inv)])


@cache
def estimate_errors() -> ca.Function:
    """Squared errors of an estimate: ``(e_pos^2, e_head^2, e_speed^2) = E(zhat[5], q[5])``.

    Position [m^2], heading wrapped [rad^2], forward speed [m^2/s^2].
    """
    zhat, q = ca.SX.sym("zhat", 5), ca.SX.sym("q", 5)
    dh = wrap_angle(zhat[2] - q[2])
    return ca.Function("estimate_errors", [zhat, q],
                       [(zhat[0] - q[0]) ** 2 + (zhat[1] - q[1]) ** 2, dh * dh,
                        (zhat[3] - q[3]) ** 2])


def encoder_speed_variances(counts_per_rev: int, r_hat_m: float, b_hat_m: float,
                            period_s: float) -> tuple[float, float]:
    """Variances of the encoder speeds over one period [m^2/s^2, rad^2/s^2].

    Each wheel's increment over a period carries the difference of two rounding errors of
    one count (variance 1/6 count^2); ``v = r pi (dR + dL) / (cpr T)`` and
    ``w = r pi (dR - dL) / (cpr b T)``.
    """
    scale = r_hat_m * math.pi / (counts_per_rev * period_s)
    var = 2.0 / 6.0 * scale ** 2
    return var, var / b_hat_m ** 2
