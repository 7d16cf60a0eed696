import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from wmr_opt.control.smc import SMCConfig, control_law, guidance_signals
from wmr_opt.errors import ConfigError
from wmr_opt.model.dynamics import reduced_rhs
from wmr_opt.model.params import PlantBatch, RobotParams, UncertaintyBox
from wmr_opt.sim.batch import BatchInputs, RunSettings, simulate_batch
from wmr_opt.trajectory import CircleTrajectory, FigureEightTrajectory

PAPER_Q0 = np.array([0.28, 0.395, math.radians(5.0), 0.0, 0.0])
CIRCLE = CircleTrajectory((0.3, 0.9), 0.5, 0.1, -math.pi / 2, 20.0)


def _run(trajectory, plants, cps, q0, *, disturbance_amplitude_Nm=None, record=False,
         backend="auto", threads=None, progress=None, **settings):
    """simulate_batch with the per-sample inputs and settings spelled out."""
    inputs = BatchInputs(plants, cps, q0, disturbance_amplitude_Nm)
    return simulate_batch(trajectory, inputs, RunSettings(**settings), record=record,
                          backend=backend, threads=threads, progress=progress)


def test_guidance_signals_match_central_differences():
    """p', p'', fp, Psi', Psi'' from CasADi against finite differences along a motion."""
    params = RobotParams().as_vector()
    ref = FigureEightTrajectory((0.0, 0.0), 0.4, 30.0, 30.0)

    def u_of(t):
        return np.array([1.0 + 0.5 * np.sin(t), 0.3 * np.cos(2 * t)])

    d = np.array([0.1, -0.1])
    sol = solve_ivp(lambda t, q: reduced_rhs(q[None], u_of(t)[None], d[None], params[None])[0],
                    (0, 6), [0.05, -0.03, 0.4, 0.05, 0.0], rtol=1e-12, atol=1e-13,
                    dense_output=True)
    g = guidance_signals()
    gamma = [5.0, 4.0]
    b1 = RobotParams().b1

    def signals(t):
        q = sol.sol(t)
        r = ref.evaluate(np.array(t))
        refv = np.concatenate([r.x.ravel(), r.y.ravel(), r.phi[:3].ravel(), [0.0]])
        vd = b1 * (u_of(t)[0] + d[0])  # the true forward acceleration
        out = g(q, refv, gamma, vd, 1e-6, 0.0)
        return [np.array(o).ravel() for o in out]

    h = 1e-4
    for t in np.linspace(1.0, 5.0, 9):
        p, pd, pdd, pn, fp, psi, psid, psidd = signals(t)
        sp, sm = signals(t + h), signals(t - h)
        assert np.allclose(pd, (sp[0] - sm[0]) / (2 * h), atol=1e-7)
        assert np.allclose(pdd, (sp[1] - sm[1]) / (2 * h), atol=1e-6)
        assert fp == pytest.approx(((sp[3] - sm[3]) / (2 * h))[0], abs=1e-7)
        dpsi = math.remainder(float(sp[5][0] - sm[5][0]), 2 * math.pi) / (2 * h)
        assert psid[0] == pytest.approx(dpsi, abs=1e-6)
        assert psidd[0] == pytest.approx(((sp[6] - sm[6]) / (2 * h))[0], abs=1e-5)


def _law_outputs(q, ref, cfg=None):
    cfg = cfg or SMCConfig()
    cp = cfg.parameter_vector(RobotParams(), UncertaintyBox())
    ref = list(ref) + [0.0] * (12 - len(ref))  # phi_r, its derivatives, not stopped
    out = control_law(cfg.accel_estimate)(q, ref, cp, RobotParams().as_vector(), [0.0, 0.0])
    return [float(o) for o in out]


def test_heading_is_four_quadrant_and_wrapped():
    # Reference moving in -x: Psi = pi; robot heading -179 deg: M must be small, not ~2 pi.
    ref = [0.0, -0.1, 0, 0, 0.0, 0.0, 0, 0]
    q = [0.0, 0.0, math.radians(-179.0), 0.1, 0.0]
    M = _law_outputs(q, ref)[8]
    assert M == pytest.approx(math.radians(-1.0), abs=1e-9)
    q = [0.0, 0.0, math.radians(179.0), 0.1, 0.0]
    assert _law_outputs(q, ref)[8] == pytest.approx(math.radians(1.0), abs=1e-9)
    # M stays in (-pi, pi] for any heading
    for phi in np.linspace(-20, 20, 81):
        M = _law_outputs([0, 0, phi, 0.1, 0], [0, 0.05, 0, 0, 0, 0.07, 0, 0])[8]
        assert -math.pi < M <= math.pi


def _hand_heading(p, pd, phi, p_min):
    """Psi and Psi' of the guarded p, by hand: P = p p_min / |p| (P = p_min (cos phi, sin phi)
    at p = 0) when |p| < p_min; Psi = atan2(P2, P1), Psi' = (P1 p2' - P2 p1') / |P|^2."""
    norm = math.hypot(*p)
    if norm >= p_min:
        P = p
    elif norm > 0:
        P = (p[0] * p_min / norm, p[1] * p_min / norm)
    else:
        P = (p_min * math.cos(phi), p_min * math.sin(phi))
    return math.atan2(P[1], P[0]), (P[0] * pd[1] - P[1] * pd[0]) / (P[0] ** 2 + P[1] ** 2)


@pytest.mark.parametrize(("q", "case"), [
    ([0.02, 0.0, 0.7, 0.0, 0.0], "p = 0: the robot's heading"),
    ([0.0199, 0.00006, 0.3, 0.0, 0.0], "0 < |p| < p_min: rescaled to p_min"),
    ([0.0199, 0.00006, 0.3, 0.05, 0.2], "0 < |p| < p_min, moving"),
    ([0.01, 0.01, -2.0, 0.05, 0.2], "|p| >= p_min: untouched"),
])
def test_guard_rescales_p_to_p_min_and_keeps_its_direction(q, case):
    # ref: x_r = 0 moving at 0.1 m/s in x, y'' = 0.05; gamma 5: p = r' - 5 (q - r)
    ref = [0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.05, 0.0] + [0.0] * 4  # phi_r.., not stopped
    cfg = SMCConfig(heading_blend_speed_mps=0.0)  # the guard alone, without the blend
    p_min = cfg.p_min_mps
    x, y, phi, v, w = q
    p = (0.1 - 5.0 * x, 0.0 - 5.0 * y)
    pd = (0.0 - 5.0 * (v * math.cos(phi) - 0.1), 0.05 - 5.0 * v * math.sin(phi))
    psi, psid = _hand_heading(p, pd, phi, p_min)
    g = [np.array(o).ravel() for o in guidance_signals()(q, ref, [5.0, 5.0], 0.0, p_min,
                                                          0.0)]
    assert g[0] == pytest.approx(p, abs=1e-15) and g[1] == pytest.approx(pd, abs=1e-15)
    assert g[3][0] == pytest.approx(math.hypot(*p), rel=1e-12)  # |p| reported unguarded
    assert g[5][0] == pytest.approx(psi, abs=1e-12), case
    assert g[6][0] == pytest.approx(psid, rel=1e-9), case
    out = _law_outputs(q, ref, cfg)
    assert all(math.isfinite(val) for val in out)
    M = math.remainder(psi - phi, 2 * math.pi)
    assert out[8] == pytest.approx(M, abs=1e-12)
    assert out[5] == pytest.approx(psid - w + cfg.rho * M, rel=1e-9)  # s2 uses them


def test_paper_sign_diverges_corrected_converges():
    cfg_ok = SMCConfig()
    cfg_paper = SMCConfig(heading_switch="paper")
    rp, box = RobotParams(), UncertaintyBox()
    cps = np.stack([cfg_ok.parameter_vector(rp, box), cfg_paper.parameter_vector(rp, box)])
    plants = PlantBatch.single(rp, (0.3, 0.3)).concat(PlantBatch.single(rp, (0.3, 0.3)))
    res = _run(CIRCLE, plants, cps, PAPER_Q0)
    m = res.metrics
    assert not m["diverged"][0] and m["t_settle_1mm_s"][0] < 3.0
    assert m["rms_error_m"][0] < 1e-4
    assert m["diverged"][1] and m["diverged_at_s"][1] < 5.0


def test_config_validation():
    with pytest.raises(ConfigError, match="controller.gamma"):
        SMCConfig(gamma=(5.0, -1.0))
    with pytest.raises(ConfigError, match="controller.accel_estimate"):
        SMCConfig(accel_estimate="guess")
    with pytest.raises(ConfigError, match="controller.rho"):
        SMCConfig(rho=float("inf"))
    assert SMCConfig(gamma=3.0).gamma == (3.0, 3.0)
