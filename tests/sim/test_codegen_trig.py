"""The generated code's own sine and cosine (``codegen.C_TRIG``) against libm / NumPy.

Compiled with the kernels' flags (``-ffast-math`` included), in a SIMD loop as the kernels
call them, and compared in units in the last place over the angles a simulation meets
(headings of many turns) and far beyond, with the special values.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest


@pytest.fixture(scope="module")
def trig(c_trig_loop):
    """``trig(x) -> (sin, cos)`` through the compiled C."""
    fn = c_trig_loop("trig", "a1[i] = wmr_sin(a0[i]);\n        a2[i] = wmr_cos(a0[i]);", 3)
    dp = ctypes.POINTER(ctypes.c_double)

    def run(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.ascontiguousarray(x, dtype=float)
        s, c = np.empty_like(x), np.empty_like(x)
        fn(len(x), *(a.ctypes.data_as(dp) for a in (x, s, c)))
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
