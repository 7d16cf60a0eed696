"""The generated code's own arc tangent (``codegen.C_TRIG``'s ``wmr_atan2``) against libm.

Compiled with the kernels' flags (``-ffast-math`` included), in a SIMD loop as the law
calls it, and compared in units in the last place over every quadrant, wide ranges of
magnitude and the edges of its reduction, with the signed zeros.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from wmr_opt import cbuild
from wmr_opt.sim.codegen import C_TRIG
from wmr_opt.sim.kernel import CFLAGS, LDFLAGS

_SOURCE = "#include <math.h>\n#include <stdint.h>\n" + C_TRIG + r"""
void arc(int64_t n, const double *restrict y, const double *restrict x, double *restrict a)
{
    #pragma omp simd
    for (int64_t i = 0; i < n; i++) {
        a[i] = wmr_atan2(y[i], x[i]);
    }
}
"""


@pytest.fixture(scope="module")
def arc():
    """``arc(y, x) -> atan2(y, x)`` through the compiled C."""
    path = cbuild.build_shared(_SOURCE, "wmr_test_atan2", CFLAGS, LDFLAGS, "the atan2 test")
    assert path is not None, "a C compiler is needed (the CI installs gcc)"
    lib = ctypes.CDLL(str(path))
    dp = ctypes.POINTER(ctypes.c_double)
    lib.arc.argtypes = [ctypes.c_int64, dp, dp, dp]
    lib.arc.restype = None

    def run(y: np.ndarray, x: np.ndarray) -> np.ndarray:
        y, x = (np.ascontiguousarray(v, dtype=float) for v in np.broadcast_arrays(y, x))
        a = np.empty_like(x)
        lib.arc(len(x), *(v.ctypes.data_as(dp) for v in (y, x, a)))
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
