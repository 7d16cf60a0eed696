"""Shared fixtures of the simulator's tests."""

from __future__ import annotations

import ctypes

import pytest

from wmr_opt import cbuild
from wmr_opt.sim.codegen import C_TRIG
from wmr_opt.sim.kernel import CFLAGS, LDFLAGS


def _c_trig_loop(name: str, loop_body: str, arrays: int) -> ctypes._CFuncPtr:
    """``name(n, a0, a1, ...)``: ``loop_body`` over ``i < n`` in a SIMD loop, with C_TRIG.

    Compiled with the kernels' flags (``-ffast-math`` included), as the kernels call the
    generated code's own functions; ``arrays`` double arrays ``a0, a1, ...`` of ``n``.
    """
    params = ", ".join(f"double *restrict a{k}" for k in range(arrays))
    source = ("#include <math.h>\n#include <stdint.h>\n" + C_TRIG
              + f"\nvoid {name}(int64_t n, {params})\n{{\n    #pragma omp simd\n"
              f"    for (int64_t i = 0; i < n; i++) {{\n        {loop_body}\n    }}\n}}\n")
    path = cbuild.build_shared(source, f"wmr_test_{name}", CFLAGS, LDFLAGS, f"the {name} test")
    assert path is not None, "a C compiler is needed (the CI installs gcc)"
    fn = getattr(ctypes.CDLL(str(path)), name)
    fn.argtypes = [ctypes.c_int64] + [ctypes.POINTER(ctypes.c_double)] * arrays
    fn.restype = None
    return fn


@pytest.fixture(scope="module")
def c_trig_loop():
    """``c_trig_loop(name, loop_body, arrays)``: see :func:`_c_trig_loop`."""
    return _c_trig_loop
