"""The heading blend at low speed and the arrival mode of the law (docs/equations.md §6)."""

import math

import casadi as ca
import numpy as np
import pytest

from wmr_opt.control.heading import blended_heading, smoothstep5
from wmr_opt.control.smc import SMCConfig, control_law, guidance_signals
from wmr_opt.errors import ConfigError
from wmr_opt.model.params import RobotParams, UncertaintyBox

P_MIN, SCALE = 1e-3, 0.02
PHR = [0.3, 0.2, -0.1]  # phi_r [rad], phi_r' [rad/s], phi_r'' [rad/s^2]
DIRECTION = 2.0  # direction of p [rad], far from phi_r


def _heading(r, pd=(0.01, -0.02), pdd=(0.03, 0.01), phr=PHR):
    """Psi, Psi', Psi'' of the blended target at |p| = r."""
    P = [r * math.cos(DIRECTION), r * math.sin(DIRECTION)]
    out = blended_heading()(P, list(pd), list(pdd), phr, SCALE, P_MIN)
    return np.array([float(o) for o in out])


@pytest.mark.parametrize("edge", [P_MIN, SCALE])
def test_blend_is_continuous_across_its_edges(edge):
    """Psi, Psi', Psi'' have no jump at |p| = p_min nor at the blend speed.

    The change across an edge vanishes with the step h (at least linearly: no jump); w is
    C2 in |p|, so Psi'' is continuous with a finite slope there.
    """
    jumps = {h: np.abs(_heading(edge + h) - _heading(edge - h)) for h in (1e-7, 1e-9)}
    assert np.all(jumps[1e-9] <= jumps[1e-7] / 50 + 1e-15)
    assert np.all(jumps[1e-9] < [1e-8, 1e-7, 1e-4])
    # the blend really turns Psi from phi_r (at p_min) to the direction of p (at the scale)
    assert _heading(P_MIN)[0] == pytest.approx(PHR[0], abs=1e-12)
    assert _heading(SCALE)[0] == pytest.approx(DIRECTION, abs=1e-12)


def test_blend_weight_is_c2():
    x = ca.SX.sym("x")
    w = smoothstep5(x)
    dw = ca.jacobian(w, x)
    ddw = ca.jacobian(dw, x)
    f = ca.Function("w", [x], [w, dw, ddw])
    for edge, value in ((0.0, 0.0), (1.0, 1.0)):
        for side in (-1e-9, 1e-9):
            out = [float(v) for v in f(edge + side)]
            assert out[0] == pytest.approx(value, abs=1e-8)
            assert abs(out[1]) < 1e-7 and abs(out[2]) < 1e-7


def test_blend_is_atan2_above_the_scale_and_phi_r_at_rest():
    g = guidance_signals()
    ref = [0.0, 0.05, 0.01, 0.0, 0.0, 0.03, -0.02, 0.0, *PHR, 0.0]
    q = [0.001, -0.002, 0.4, 0.05, 0.1]
    gamma = [5.0, 5.0]
    on = [np.array(o).ravel() for o in g(q, ref, gamma, 0.02, P_MIN, SCALE)]
    off = [np.array(o).ravel() for o in g(q, ref, gamma, 0.02, P_MIN, 0.0)]
    assert on[3][0] > SCALE  # |p| above the blend speed: today's law
    for k in (5, 6, 7):
        assert on[k][0] == pytest.approx(off[k][0], rel=1e-12, abs=1e-14)
    # at rest on the reference: p = 0, the target is the reference heading
    rest_ref = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, *PHR, 0.0]
    at_rest = [np.array(o).ravel() for o in g([0, 0, 0.1, 0, 0], rest_ref, gamma, 0.0, P_MIN,
                                              SCALE)]
    assert at_rest[3][0] == 0.0
    assert at_rest[5][0] == pytest.approx(PHR[0], abs=1e-12)
    assert at_rest[6][0] == pytest.approx(PHR[1], abs=1e-12)
    assert at_rest[7][0] == pytest.approx(PHR[2], abs=1e-12)


def test_blended_derivatives_match_finite_differences():
    """Psi' and Psi'' of the blend are the time derivatives of Psi along a motion."""
    p0, v0, a0 = np.array([0.004, 0.006]), np.array([0.01, -0.02]), np.array([0.03, 0.01])
    j0 = np.array([-0.02, 0.05])

    def at(t):
        P = p0 + v0 * t + 0.5 * a0 * t**2 + j0 * t**3 / 6
        Pd, Pdd = v0 + a0 * t + 0.5 * j0 * t**2, a0 + j0 * t
        phr = [PHR[0] + PHR[1] * t + 0.5 * PHR[2] * t**2, PHR[1] + PHR[2] * t, PHR[2]]
        return np.array([float(o) for o in blended_heading()(P, Pd, Pdd, phr, SCALE, P_MIN)])

    h = 1e-4
    for t in (0.0, 0.1, 0.3):
        mid, up, down = at(t), at(t + h), at(t - h)
        assert SCALE > np.linalg.norm(p0 + v0 * t) > P_MIN  # inside the blend
        assert mid[1] == pytest.approx((up[0] - down[0]) / (2 * h), abs=1e-6)
        assert mid[2] == pytest.approx((up[1] - down[1]) / (2 * h), abs=1e-5)


def _law(q, ref, **cfg):
    c = SMCConfig(**cfg)
    cp = c.parameter_vector(RobotParams(), UncertaintyBox())
    out = control_law(c.accel_estimate)(q, ref, cp, RobotParams().as_vector(), [0.0, 0.0])
    return [float(o) for o in out]


def test_arrival_mode_holds_the_goal_with_the_reference_heading():
    goal = [1.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0]
    near = [1.0005, 2.0, 0.52, 0.0, 0.0]
    arrived = _law(near, [*goal, 1.0])
    assert arrived[9] == 1.0
    assert arrived[8] == pytest.approx(-0.02, abs=1e-12)  # M = wrap(phi_r - phi)
    assert _law(near, [*goal, 0.0])[9] == 0.0  # the reference has not stopped
    assert _law([1.01, 2.0, 0.52, 0.0, 0.0], [*goal, 1.0])[9] == 0.0  # too far
    assert _law([1.0005, 2.0, 0.7, 0.0, 0.0], [*goal, 1.0])[9] == 0.0  # heading off
    assert _law(near, [*goal, 1.0], arrival_position_tol_m=0.0)[9] == 0.0  # off
    # 0.5 mm ahead along the heading: the signed speed target backs the robot up
    ahead = [1.0 + 0.0005 * math.cos(0.5), 2.0 + 0.0005 * math.sin(0.5), 0.5, 0.0, 0.0]
    out = _law(ahead, [*goal, 1.0])
    assert out[9] == 1.0 and out[4] > 0  # s1 = v - p.h > 0: u1 brakes / reverses
    assert out[0] < 0
    # 5 mm ahead: not arrived, but still held (the hold corrects the error along phi_r)
    far_ahead = [1.0 + 0.005 * math.cos(0.5), 2.0 + 0.005 * math.sin(0.5), 0.5, 0.0, 0.0]
    out = _law(far_ahead, [*goal, 1.0])
    assert out[9] == 0.0
    assert out[4] == pytest.approx(5.0 * 0.005, rel=1e-9)  # hold: s1 = 0 - p.h = gamma e_h
    assert out[0] < 0


def test_blend_speed_must_exceed_the_guard():
    with pytest.raises(ConfigError, match="heading_blend_speed_mps"):
        SMCConfig(heading_blend_speed_mps=5e-4)
    assert SMCConfig(heading_blend_speed_mps=0.0).heading_blend_speed_mps == 0.0


#: sha256 of today's law (the variant without blend and arrival) as an instruction list,
#: taken from the law before the blend existed (CasADi 3.8.2).
TODAY_LAW_DIGEST = "d19156512a952c1c8ba699e331aaf19b2f7b4162c6dd6434811511c6861497dc"


def _instruction_digest(fn, n_outputs):
    import hashlib

    items = []
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        if op == ca.OP_OUTPUT and fn.instruction_output(k)[0] >= n_outputs:
            continue
        if op == ca.OP_CONST:
            items.append(f"c{fn.instruction_constant(k)!r}")
        elif op == ca.OP_INPUT:
            items.append(f"i{fn.instruction_input(k)[:2]}")
        elif op == ca.OP_OUTPUT:
            items.append(f"o{fn.instruction_output(k)}")
        else:
            items.append(f"{op}")
    return hashlib.sha256(" ".join(items).encode()).hexdigest()


@pytest.mark.skipif(ca.__version__ != "3.8.2", reason="digest taken with CasADi 3.8.2")
def test_law_without_blend_and_arrival_is_todays_instruction_for_instruction():
    assert _instruction_digest(control_law("nominal", False, False), 9) == TODAY_LAW_DIGEST
    assert _instruction_digest(control_law("nominal"), 9) != TODAY_LAW_DIGEST
