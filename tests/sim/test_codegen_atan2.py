"""The generated code's own arc tangent (``codegen.C_TRIG``'s ``wmr_atan2``) against libm.

Compiled with the kernels' flags (``-ffast-math`` included), in a SIMD loop as the law
calls it, and compared in units in the last place over every quadrant, wide ranges of
magnitude and the edges of its reduction, with the signed zeros.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest


@pytest.fixture(scope="module")
def arc(c_trig_loop):
    """``arc(y, x) -> atan2(y, x)`` through the compiled C."""
    fn = c_trig_loop("arc", "a2[i] = wmr_atan2(a0[i], a1[i]);", 3)
    dp = ctypes.POINTER(ctypes.c_double)

    def run(y: np.ndarray, x: np.ndarray) -> np.ndarray:
        y, x = (np.ascontiguousarray(v, dtype=float) for v in np.broadcast_arrays(y, x))
        a = np.empty_like(x)
        fn(len(x), *(v.ctypes.data_as(dp) for v in (y, x, a)))
        return a

    return run


def _ulps(got: np.ndarray, want: np.ndarray) -> np.ndarray:
    """|got - want| in units of the last place of ``want``."""
    return np.abs(got - want) / np.spacing(np.maximum(np.abs(want), 2.0 ** -1022))


@pytest.mark.parametrize("decades", [0.0, 3.0, 12.0])
def test_arc_tangent_is_within_two_ulp_of_libm(arc, decades):
    rng = np.random.default_rng(int(decades) + 1)
    n = 200_000
    y = rng.uniform(-1.0, 1.0, n) * 10.0 ** rng.uniform(-decades, decades, n)
    x = rng.uniform(-1.0, 1.0, n) * 10.0 ** rng.uniform(-decades, decades, n)
    assert np.max(_ulps(arc(y, x), np.arctan2(y, x))) <= 2.0


def test_the_edges_of_the_reduction_and_the_octants(arc):
    # a / b at and next to fdlibm's range edges 7/16 and 11/16, and |y| = |x|
    t = np.array([7 / 16, 11 / 16, 1.0])
    t = np.concatenate([t, np.nextafter(t, 0.0), np.nextafter(t, 2.0)])
    signs = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]], dtype=float)
    for sy, sx in signs:
        for y, x in ((t, np.ones_like(t)), (np.ones_like(t), t)):
            got, want = arc(sy * y, sx * x), np.arctan2(sy * y, sx * x)
            assert np.max(_ulps(got, want)) <= 2.0


def test_signed_zeros_and_infinities_as_libm(arc):
    y = np.array([0.0, -0.0, 0.0, -0.0, 1.0, -1.0, 0.0, 1.0, 1.0, -1.0])
    x = np.array([1.0, 1.0, -0.0, -0.0, 0.0, -0.0, -1.0, np.inf, -np.inf, np.inf])
    got, want = arc(y, x), np.arctan2(y, x)
    assert np.array_equal(got, want)
    assert np.array_equal(np.signbit(got), np.signbit(want))
    assert np.isnan(arc(np.array([np.inf]), np.array([np.inf])))[0]
