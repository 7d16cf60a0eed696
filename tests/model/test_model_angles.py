import math

import casadi as ca
import numpy as np
import pytest

from wmr_opt.model.angles import wrap_angle

PI = math.pi


@pytest.mark.parametrize(("angle", "expected"), [
    (-PI, PI), (PI, PI), (3 * PI, PI), (-3 * PI, PI), (5 * PI, PI),
    (0.0, 0.0), (2 * PI, 0.0), (-2 * PI, 0.0), (4 * PI, 0.0),
    (PI + 0.25, -PI + 0.25), (-PI + 0.25, -PI + 0.25), (PI - 0.25, PI - 0.25),
    (7.0, 7.0 - 2 * PI), (-7.0, -7.0 + 2 * PI),
])
def test_interval_ends_and_multiples(angle, expected):
    got = float(wrap_angle(angle))
    assert got == pytest.approx(expected, abs=1e-12)
    assert -PI < got <= PI


def test_numpy_array_stays_in_the_half_open_interval():
    a = np.concatenate([np.linspace(-8 * PI, 8 * PI, 20001), PI * np.arange(-8, 9)])
    w = wrap_angle(a)
    assert w.shape == a.shape
    assert np.all(w > -PI) and np.all(w <= PI)
    # far out, 2 pi k is inexact: the interval holds to rounding of order |a| eps
    far = np.linspace(-1e3, 1e3, 20001)
    wf = wrap_angle(far)
    slack = 8 * np.finfo(float).eps * np.abs(far)
    assert np.all(wf > -PI - slack) and np.all(wf <= PI + slack)
    # same angle: the difference is a whole number of turns
    turns = (a - w) / (2 * PI)
    assert np.allclose(turns, np.round(turns), atol=1e-9)


def test_numpy_and_casadi_agree_on_a_grid():
    a = np.concatenate([np.linspace(-9.5, 9.5, 1001), PI * np.arange(-6, 7)])
    x = ca.SX.sym("x")
    f = ca.Function("wrap", [x], [wrap_angle(x)])
    via_sx = np.array(f(ca.DM(a))).ravel()
    m = ca.MX.sym("m")
    via_mx = np.array(ca.Function("wrap_mx", [m], [wrap_angle(m)])(ca.DM(a))).ravel()
    via_np = wrap_angle(a)
    np.testing.assert_array_equal(via_sx, via_np)
    np.testing.assert_array_equal(via_mx, via_np)
    assert isinstance(wrap_angle(x), ca.SX) and isinstance(wrap_angle(m), ca.MX)


def test_no_trigonometry_in_the_casadi_expression():
    x = ca.SX.sym("x")
    text = str(wrap_angle(x))
    assert "ceil" in text and not any(op in text for op in ("sin", "cos", "atan"))
