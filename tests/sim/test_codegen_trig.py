"""The generated code's own sine and cosine (``codegen.C_TRIG``) against libm / NumPy.

Compiled with the kernels' flags (``-ffast-math`` included), in a SIMD loop as the kernels
call them, and compared in units in the last place over the angles a simulation meets
(headings of many turns) and far beyond, with the special values.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from wmr_opt import cbuild
from wmr_opt.sim.codegen import C_TRIG
from wmr_opt.sim.kernel import CFLAGS, LDFLAGS

_SOURCE = "#include <math.h>\n#include <stdint.h>\n" + C_TRIG + r"""
void trig(int64_t n, const double *restrict x, double *restrict s, double *restrict c)
{
    #pragma omp simd
    for (int64_t i = 0; i < n; i++) {
        s[i] = wmr_sin(x[i]);
        c[i] = wmr_cos(x[i]);
    }
}
"""


@pytest.fixture(scope="module")
def trig():
    """``trig(x) -> (sin, cos)`` through the compiled C."""
    path = cbuild.build_shared(_SOURCE, "wmr_test_trig", CFLAGS, LDFLAGS, "the trig test")
    assert path is not None, "a C compiler is needed (the CI installs gcc)"
    lib = ctypes.CDLL(str(path))
    dp = ctypes.POINTER(ctypes.c_double)
    lib.trig.argtypes = [ctypes.c_int64, dp, dp, dp]
    lib.trig.restype = None

    def run(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.ascontiguousarray(x, dtype=float)
        s, c = np.empty_like(x), np.empty_like(x)
        lib.trig(len(x), *(a.ctypes.data_as(dp) for a in (x, s, c)))
        return s, c

    return run


def _ulps(got: np.ndarray, want: np.ndarray) -> np.ndarray:
    """|got - want| in units of the last place of ``want`` (of the smallest normal near 0)."""
    return np.abs(got - want) / np.spacing(np.maximum(np.abs(want), 2.0 ** -1022))


@pytest.mark.parametrize("bound", [4.0, 100.0, 1e4])
def test_sine_and_cosine_are_within_two_ulp_of_libm(trig, bound):
    rng = np.random.default_rng(int(bound))
    x = np.concatenate([rng.uniform(-bound, bound, 200_000),
                        np.arange(-64, 65) * (np.pi / 4),  # the quadrants' edges
                        np.nextafter(np.arange(-64, 65) * (np.pi / 4), np.inf)])
    s, c = trig(x)
    # near a zero of the function the relative error of the reduced argument shows:
    # measure there against the argument's own size, as libm's error bound does
    floor = np.spacing(1.0) * 1e-16
    assert np.max(_ulps(s, np.sin(x))[np.abs(np.sin(x)) > floor]) <= 2.0
    assert np.max(_ulps(c, np.cos(x))[np.abs(np.cos(x)) > floor]) <= 2.0
    assert np.max(np.abs(s - np.sin(x))) <= 2.3e-16
    assert np.max(np.abs(c - np.cos(x))) <= 2.3e-16


def test_small_arguments_and_signed_zero(trig):
    x = np.array([0.0, -0.0, 1e-300, -1e-300, 1e-8, -1e-8, 2.0 ** -30])
    s, c = trig(x)
    assert np.array_equal(s, np.sin(x))
    assert np.all(c == 1.0)


def test_far_arguments_stay_accurate_and_bounded(trig):
    x = np.random.default_rng(3).uniform(-1e9, 1e9, 10_000)
    s, c = trig(x)
    assert np.max(np.abs(s - np.sin(x))) < 1e-7
    assert np.max(np.abs(c - np.cos(x))) < 1e-7
    assert np.all(np.abs(s) <= 1.0) and np.all(np.abs(c) <= 1.0)


def test_an_infinite_or_nan_argument_gives_nan(trig):
    s, c = trig(np.array([np.inf, -np.inf, np.nan]))
    assert np.all(np.isnan(s)) and np.all(np.isnan(c))
