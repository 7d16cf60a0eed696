"""The accumulator and metric declarations drive both back ends of the kernel."""

import ctypes
import subprocess

import casadi as ca
import numpy as np
import pytest

from wmr_opt.sim import kernel
from wmr_opt.sim.accumulators import (
    ACCUMULATORS,
    SIGNAL_NAMES,
    Accumulator,
    accumulator_names,
    emit_update,
    update_function,
    updated,
)
from wmr_opt.sim.codegen import emit
from wmr_opt.sim.metrics import (
    CHATTER_METRIC,
    CRITERIA_METRICS,
    LOWER_BOUND_METRICS,
    METRIC_DESCRIPTIONS,
    METRIC_NAMES,
    METRICS,
    finalize,
)

NEEDS_CC = pytest.mark.skipif(kernel.find_compiler() is None,
                              reason="no C compiler on this machine")

#: The real declaration plus two toy accumulators, as a new metric would add them.
TOY = ACCUMULATORS + (
    Accumulator("sum_abs_s1", 0.0, lambda a, s: a["sum_abs_s1"] + s["live"] * ca.fabs(s["s1"])),
    Accumulator("last_saturated_s", -1.0,
                lambda a, s: ca.if_else(s["sat"] * s["live"] > 0.5, s["t"],
                                        a["last_saturated_s"])),
)


def test_kernel_rows_and_start_values_come_from_the_declaration():
    assert kernel.ACC_NAMES == accumulator_names(ACCUMULATORS)
    start = kernel.initial_accumulators(3)
    assert start.shape == (len(ACCUMULATORS), 3)
    for row, acc in zip(start, ACCUMULATORS, strict=True):
        assert np.array_equal(row, np.full(3, acc.start)), acc.name
    # only the divergence check's and the arrival flag's rows are written by the kernel
    assert {ACCUMULATORS[j].name for j in range(len(ACCUMULATORS))
            if j not in updated()} == {"alive", "diverged_at_s", "last_not_arrived_s",
                                       "arrived_last"}


def test_metric_name_sets_are_derived_from_the_declaration():
    assert METRIC_NAMES == tuple(m.name for m in METRICS)
    assert set(METRIC_DESCRIPTIONS) == set(METRIC_NAMES)
    assert LOWER_BOUND_METRICS == ("min_p_norm_mps",)
    assert CRITERIA_METRICS == tuple(n for n in METRIC_NAMES
                                     if n not in ("diverged", "diverged_at_s", "frames_dropped"))
    assert CHATTER_METRIC in CRITERIA_METRICS
    finals = finalize(kernel.initial_accumulators(2), 1e-3)
    assert tuple(finals) == METRIC_NAMES and finals["diverged"].dtype == bool
    with pytest.raises(ValueError, match="accumulator rows"):
        finalize(np.zeros((3, 2)), 1e-3)


def test_a_toy_accumulator_appears_in_both_generated_back_ends():
    rows = updated(TOY)
    j_toy = accumulator_names(TOY).index("sum_abs_s1")
    assert j_toy in rows and update_function(TOY).n_out() == len(rows)
    source = kernel._c_source("nominal", TOY)
    assert f"acc[{j_toy} * n + i] = " in source
    assert f"acc[{j_toy} * n + i] = " not in kernel._c_source("nominal")
    update = kernel.numpy_accumulator_update(TOY)
    acc = [np.zeros(2) for _ in TOY]
    sig = dict(t=0.5, err=np.zeros(2), tau1=np.zeros(2), tau2=np.zeros(2),
               s1=np.array([-2.0, 3.0]), s2=np.zeros(2), pn=np.ones(2), sat=np.array([1.0, 0.0]),
               live=np.array([1.0, 0.0]), after=np.zeros(2), est_pos2=np.zeros(2),
               est_head2=np.zeros(2), est_speed2=np.zeros(2), est_after=np.zeros(2),
               dropped=np.zeros(2))
    new = dict(zip([TOY[j].name for j in rows],
                   update(acc, [sig[n] for n in SIGNAL_NAMES]), strict=True))
    assert list(new["sum_abs_s1"]) == [2.0, 0.0]
    assert list(new["last_saturated_s"]) == [0.5, 0.0]


def test_select_is_fused_and_outputs_may_overwrite_inputs():
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    # both new values read the old x and y: a swap needs every read before any write
    fn = ca.Function("swap", [x, y], [ca.if_else(x > y, y, x), x + y])
    lines = emit(fn, [["v[0]"], ["v[1]"]], [["v[0]"], ["v[1]"]], "numpy", ssa=True)
    assert not any("0.0)" in ln for ln in lines)  # no if_else_zero(..., 0.0) halves left
    for v0, v1 in ((1.0, 2.0), (5.0, -1.0)):
        ns = {"np": np, "v": [np.array(v0), np.array(v1)]}
        exec("\n".join(lines), ns)  # noqa: S102
        assert [float(ns["v"][0]), float(ns["v"][1])] == [min(v0, v1), v0 + v1]
    c_lines = emit(fn, [["v[0]"], ["v[1]"]], [["v[0]"], ["v[1]"]], "c", ssa=True)
    first_write = min(i for i, ln in enumerate(c_lines) if ln.startswith("v["))
    assert all(i < first_write for i, ln in enumerate(c_lines) if "= v[" in ln)


def _c_update(tmp_path, accumulators):
    """Compile the generated C update alone, with the kernel's flags."""
    rows = updated(accumulators)
    acc = [f"acc[{j} * n + i]" for j in range(len(accumulators))]
    sig = [f"sig[{j} * n + i]" for j in range(len(SIGNAL_NAMES))]
    body = "\n        ".join(emit_update(accumulators, acc, sig, [acc[j] for j in rows], "c"))
    src = tmp_path / "update.c"
    src.write_text("#include <math.h>\n#include <stdint.h>\n"
                   "void update(int64_t n, const double *restrict sig, double *restrict acc)\n"
                   "{\n    #pragma omp simd\n    for (int64_t i = 0; i < n; i++) {\n        "
                   f"{body}\n    }}\n}}\n")
    obj, lib = tmp_path / "update.o", tmp_path / "update.so"
    cc = kernel.find_compiler()
    subprocess.run([cc, *kernel.CFLAGS, "-c", str(src), "-o", str(obj)], check=True)
    subprocess.run([cc, *kernel.LDFLAGS, str(obj), "-o", str(lib), "-lm"], check=True)
    fn = ctypes.CDLL(str(lib)).update
    dp = ctypes.POINTER(ctypes.c_double)
    fn.argtypes = [ctypes.c_int64, dp, dp]
    return fn


@NEEDS_CC
def test_generated_c_and_numpy_updates_agree(tmp_path):
    """The C and NumPy updates generated from one (toy-extended) declaration agree."""
    c_update = _c_update(tmp_path, TOY)
    np_update = kernel.numpy_accumulator_update(TOY)
    rng = np.random.default_rng(3)
    n, rows = 64, updated(TOY)
    acc_c = kernel.aligned_copy(kernel.initial_accumulators(n, TOY))
    acc_np = [row.copy() for row in kernel.initial_accumulators(n, TOY)]
    for k in range(200):
        live = (rng.random(n) > 0.05 * (k > 100)).astype(float)
        sig = {"t": np.full(n, 1e-3 * k), "err": np.abs(rng.normal(0, 0.01, n)),
               "tau1": live * rng.normal(0, 5, n), "tau2": live * rng.normal(0, 5, n),
               "s1": rng.normal(size=n) * (rng.random(n) > 0.1),  # exact zeros too
               "s2": rng.normal(size=n), "pn": np.abs(rng.normal(0.1, 0.01, n)),
               "sat": (rng.random(n) > 0.7).astype(float), "live": live,
               "after": live * (k >= 50), "est_pos2": rng.random(n) * 1e-6,
               "est_head2": rng.random(n) * 1e-4, "est_speed2": rng.random(n) * 1e-4,
               "est_after": live * (k >= 60), "dropped": (rng.random(n) > 0.9) * 1.0}
        table = kernel.aligned_copy(np.stack([sig[name] for name in SIGNAL_NAMES]))
        c_update(n, kernel.as_pointer(table), kernel.as_pointer(acc_c))
        for j, value in zip(rows, np_update(acc_np, [sig[name] for name in SIGNAL_NAMES]),
                            strict=True):
            acc_np[j] = np.broadcast_to(value, (n,)).copy()
    for j, acc in enumerate(TOY):
        # sums may round differently (the C compiler contracts a * b + c into an FMA)
        np.testing.assert_allclose(acc_c[j], acc_np[j], rtol=1e-12, err_msg=acc.name)
    for name in ("last_above_1cm_s", "count_after", "s1_switches", "prev_sign_s1",
                 "has_prev", "last_saturated_s"):
        j = accumulator_names(TOY).index(name)
        assert np.array_equal(acc_c[j], acc_np[j]), name


def test_every_signal_is_described_with_its_unit():
    from wmr_opt.sim.accumulators import SIGNAL_DESCRIPTIONS, SIGNAL_NAMES

    assert tuple(SIGNAL_DESCRIPTIONS) == SIGNAL_NAMES
    for name, text in SIGNAL_DESCRIPTIONS.items():
        assert text.strip(), name
