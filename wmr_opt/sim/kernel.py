"""The batch simulation kernel: C (SIMD across samples) with a NumPy twin.

The kernel advances N closed-loop samples together over ``n_periods`` control periods:
at each control instant the sliding-mode law (a CasADi function, :mod:`wmr_opt.control`)
computes the wheel torques, which are held (zero-order hold) over ``n_sub`` RK4 steps of
the plant. Per-sample accumulators (:mod:`.accumulators`) are updated in place, so memory
does not grow with the duration unless a trace is requested.

The C source is generated from the CasADi instruction lists of the law, the plant step
and the accumulator updates (:mod:`.codegen`), compiled once with
``-O3 -march=native -ffast-math`` with the loop over samples innermost, so GCC vectorises
it and calls glibc's vector maths (libmvec). ``-ffast-math`` lets the compiler assume
that no value is NaN or infinite, so comparisons cannot be trusted to detect them: a
sample's state, input and error are instead summed and the sum's exponent bits tested
(``finite_bits`` in the generated C; any NaN or infinity makes the sum non-finite), and a
sample found non-finite, or with an error above the bound, is stopped and flagged. The
shared object is cached by the hash of its source, flags and CPU. Where no C compiler
exists the NumPy twin, generated from the same instruction lists, computes the same
formulas.
"""

from __future__ import annotations

import ctypes
import logging
import string
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import casadi as ca
import numpy as np

from wmr_opt import cbuild
from wmr_opt.control.smc import CONTROLLER_PARAM_NAMES, REFERENCE_NAMES, control_law
from wmr_opt.model.dynamics import (
    MAX_STAGE_TURN_RAD,
    rk4_step_expr,
    rk4_step_small_turn_expr,
)
from wmr_opt.sim.accumulators import (
    ACCUMULATORS,
    SIGNAL_NAMES,
    Accumulator,
    accumulator_names,
    emit_update,
    start_values,
    updated,
)
from wmr_opt.sim.codegen import C_TRIG, emit

logger = logging.getLogger(__name__)

#: Accumulator rows of the kernel, per sample (declared in :mod:`.accumulators`).
ACC_NAMES = accumulator_names(ACCUMULATORS)
#: Channels of the optional trace, recorded at every control instant.
TRACE_NAMES = ("x_m", "y_m", "phi_rad", "v_mps", "w_radps", "tau1_Nm", "tau2_Nm",
               "s1_mps", "s2_radps", "p_norm_mps", "error_m", "xhat_m", "yhat_m",
               "phihat_rad", "vhat_mps", "what_radps")
#: The ``*hat*`` channels are the state the law sees: the true state in the ideal loop, the
#: estimate in the camera loop (NaN before the first frame has arrived).

N_CPAR = len(CONTROLLER_PARAM_NAMES)
#: Columns of the reference table (:data:`wmr_opt.control.smc.REFERENCE_NAMES`).
N_REF = len(REFERENCE_NAMES)
#: Samples per SIMD vector the batch is padded to (8 doubles = one AVX-512 register).
LANES = 8
_ALIGN_BYTES = 64


@cache
def plant_step_function(small_turn: bool = False) -> ca.Function:
    """CasADi function of one RK4 step with the input held: ``q+ = S(q, u, d0, dm, d1, p, h)``.

    ``small_turn``: the step with one sine and cosine
    (:func:`~wmr_opt.model.dynamics.rk4_step_small_turn_expr`), with a second output, the
    largest heading turn of its stages [rad].
    """
    q, u, p = ca.SX.sym("q", 5), ca.SX.sym("u", 2), ca.SX.sym("p", 5)
    d0, dm, d1, h = ca.SX.sym("d0", 2), ca.SX.sym("dm", 2), ca.SX.sym("d1", 2), ca.SX.sym("h")
    if small_turn:
        return ca.Function("plant_step_small_turn", [q, u, d0, dm, d1, p, h],
                           list(rk4_step_small_turn_expr(q, u, (d0, dm, d1), p, h)))
    return ca.Function("plant_step", [q, u, d0, dm, d1, p, h],
                       [rk4_step_expr(q, u, (d0, dm, d1), p, h)])


def _soa(name: str, rows: int) -> list[str]:
    return [f"{name}[{j} * n + i]" for j in range(rows)]


#: The kernel's C source; ``$name`` fields are filled by :func:`_c_source`.
#: C: the checks of a sample at a control instant, after its law (every kernel): the error,
#: divergence (non-finite values found from their bits: -ffast-math may assume that
#: comparisons never see NaN; one sum carries any NaN or infinity), the arrival flags, and
#: the torques zeroed once the sample is stopped. ``$name`` fields as in the templates.
TICK_CHECKS = """            const double alive = ${alive};
            const double ex = q[i] - r[0], ey = q[n + i] - r[4];
            const double err = sqrt(fma(ex, ex, ey * ey));  /* explicit fma: same everywhere */
            /* Non-finite values are found from their bits: -ffast-math may assume that
               comparisons never see NaN. One sum carries any NaN or infinity. */
            const double sum = q[i] + q[n + i] + q[2 * n + i] + q[3 * n + i] + q[4 * n + i]
                               + u[i] + u[n + i] + err;
            const double ok = (finite_bits(sum) > 0.5 && err < bound) ? 1.0 : 0.0;
            const double live = (alive > 0.5 && ok > 0.5) ? 1.0 : 0.0;
            ${diverged_at} = (alive > 0.5 && ok < 0.5) ? t : ${diverged_at};
            ${alive} = live;
            ${last_not_arrived} = (live > 0.5 && arr < 0.5) ? t : ${last_not_arrived};
            ${arrived_last} = (live > 0.5) ? arr : ${arrived_last};
            u[i] = live * u[i];
            u[n + i] = live * u[n + i];
            tau1 = live * tau1;
            tau2 = live * tau2;"""


def numpy_tick_checks(acc: dict[str, np.ndarray], t: float, q: list[np.ndarray],
                      u1: np.ndarray, u2: np.ndarray, err: np.ndarray, arr: np.ndarray,
                      bound: float) -> np.ndarray:
    """The NumPy twin of :data:`TICK_CHECKS`: a sample's checks at a control instant.

    Updates the accumulator rows ``alive``, ``diverged_at_s``, ``last_not_arrived_s`` and
    ``arrived_last`` of ``acc`` in place and returns ``live`` (bool per sample): alive,
    finite (state, input and error summed as the C sums them) and within ``bound`` [m].
    """
    total = q[0] + q[1] + q[2] + q[3] + q[4] + u1 + u2 + err
    ok = np.isfinite(total) & (err < bound)
    alive = acc["alive"] > 0.5
    live = alive & ok
    acc["diverged_at_s"] = np.where(alive & ~ok, t, acc["diverged_at_s"])
    acc["alive"] = live.astype(float)
    acc["last_not_arrived_s"] = np.where(live & (arr < 0.5), t, acc["last_not_arrived_s"])
    acc["arrived_last"] = np.where(live, arr, acc["arrived_last"])
    return live


def with_checks(text: str) -> string.Template:
    """A kernel template, its ``${tick_checks}`` line replaced by :data:`TICK_CHECKS`."""
    return string.Template(text.replace("${tick_checks}", TICK_CHECKS))


_KERNEL_TEMPLATE = with_checks(
    "/* Generated by wmr_opt.sim.kernel from CasADi (${accel_estimate}). Do not edit. */\n"
    """#include <math.h>
#include <stdint.h>
#include <string.h>
${c_trig}

static inline double finite_bits(double x)
{
    uint64_t b;
    memcpy(&b, &x, sizeof b);
    return ((b & 0x7ff0000000000000ULL) != 0x7ff0000000000000ULL) ? 1.0 : 0.0;
}

${law_function}

${step_function}

void wmr_simulate(int64_t n, int64_t n_periods, int64_t n_sub, double h,
                  const double *restrict ref, const double *restrict wave,
                  const double *restrict pl, const double *restrict dc,
                  const double *restrict da, const double *restrict cp,
                  double *restrict q, double *restrict u, double *restrict acc,
                  const double *restrict opt, double *restrict trace)
{
    const double dt = opt[0], rms_after = opt[1], bound = opt[2], t0 = opt[3];
    for (int64_t k = 0; k < n_periods; k++) {
        const double t = t0 + (double)k * dt;
        const double *r = ref + ${n_ref} * k;
        const double *wv = wave + 3 * (k * n_sub);
        wmr_law(n, q, r, wv, cp, pl, dc, da, u);
        #pragma omp simd
        for (int64_t i = 0; i < n; i++) {
            ${law_outputs}
${tick_checks}
            if (trace) {
                ${tr_x_m} = q[i]; ${tr_y_m} = q[n + i]; ${tr_phi_rad} = q[2 * n + i];
                ${tr_v_mps} = q[3 * n + i]; ${tr_w_radps} = q[4 * n + i];
                ${tr_tau1_Nm} = tau1; ${tr_tau2_Nm} = tau2; ${tr_s1_mps} = s1;
                ${tr_s2_radps} = s2; ${tr_p_norm_mps} = pn; ${tr_error_m} = err;
                ${tr_xhat_m} = q[i]; ${tr_yhat_m} = q[n + i]; ${tr_phihat_rad} = q[2 * n + i];
                ${tr_vhat_mps} = q[3 * n + i]; ${tr_what_radps} = q[4 * n + i];
            }
            const double after = (t >= rms_after - 1e-12) ? live : 0.0;
            /* the ideal loop: the law's state is the true one; no frames */
            const double est_pos2 = 0.0, est_head2 = 0.0, est_speed2 = 0.0, dropped = 0.0;
            const double est_after = after;
            ${acc_body}
        }
        for (int64_t j = 0; j < n_sub; j++) {
            ${substep_call}
        }
    }
}
""")


#: Rows of the kernel's ``u`` array: the plant input, then the law's other outputs (the
#: law runs in a loop of its own, so it compiles the same way in every kernel), then the
#: plant step's own row (1 where a stage turned too far for its small-turn step).
U_ROWS = ("u1", "u2", "tau1", "tau2", "s1", "s2", "pn", "sat", "arr", "wide_turn")
#: Rows of ``u`` the law writes.
_LAW_ROWS = 9


#: Row of the heading blend speed [m/s] in the kernel's controller parameters ``cp``.
_BLEND_ROW = CONTROLLER_PARAM_NAMES.index("heading_blend_speed_mps")
#: C: whether the heading blend acts on sample ``i`` (its blend speed is on and ``|p|``,
#: the law's first pass's ``pn`` row, is below it).
_BLEND_ACTS = (f"(cp[{_BLEND_ROW} * n + i] > 0.0 && u[{U_ROWS.index('pn')} * n + i] < "
               f"cp[{_BLEND_ROW} * n + i])")
#: C signature of a law pass: ``(n, x, r, wv, cp, pl, dc, da, u)``.
_LAW_ARGS = ("    int64_t n, const double *restrict x, const double *restrict r,\n"
             "    const double *restrict wv, const double *restrict cp,\n"
             "    const double *restrict pl, const double *restrict dc,\n"
             "    const double *restrict da, double *restrict u)")


def _law_pass(name: str, law: ca.Function, ref: list[str], blended: bool) -> str:
    """C: one pass of the law over every sample, out of line.

    ``blended``: the pass of the law with the heading blend, which writes its outputs only
    where the blend acts (``|p|`` below the sample's blend speed, read from the first
    pass's ``pn`` row before it is overwritten); else every output is written.
    """
    dist_now = ["(dc[i] + da[i] * wv[0])", "(dc[n + i] + da[n + i] * wv[0])"]
    law_in = [_soa("x", 5), ref, _soa("cp", N_CPAR), _soa("pl", 5), dist_now]
    outs = [f"u[{j} * n + i]" for j in range(_LAW_ROWS)]
    targets = [f"o{j}" for j in range(_LAW_ROWS)] if blended else outs
    law_out = [[t] for t in targets[:8]] + [[""], [targets[8]]]
    lines = emit(law, law_in, law_out, "c", "a", reciprocals=True)
    if blended:
        lines = [f"const double on = {_BLEND_ACTS} ? 1.0 : 0.0;",
                 "double " + ", ".join(targets) + ";", *lines,
                 *(f"{o} = (on > 0.5) ? {t} : {o};" for o, t in zip(outs, targets,
                                                                   strict=True))]
    body = "\n        ".join(lines)
    return (f"static void __attribute__((noinline)) {name}(\n{_LAW_ARGS}\n{{\n"
            "    #pragma omp simd\n    for (int64_t i = 0; i < n; i++) {\n"
            f"        {body}\n    }}\n}}")


def law_function(accel_estimate: str, blend: bool, arrival: bool,
                 name: str = "wmr_law", ref: list[str] | None = None,
                 blend_always: bool = False) -> str:
    """C: ``name(n, x, r, wv, cp, pl, dc, da, u)``, the law for every sample into ``u``.

    ``x`` holds the law's state (5 rows of ``n``), ``r`` the reference row shared by all
    samples (or, with ``ref`` given, the expressions of a per-sample reference), and the
    outputs go to the rows :data:`U_ROWS` of ``u``. The law is out of line, compiled from
    the same text in every kernel: with ``-ffast-math`` code may be rounded differently in
    different surroundings, and the ideal loop and the camera loop with a perfect camera
    must agree bit for bit.

    With the heading blend (``blend``), the law runs in two passes: the law without the
    blend for every sample, then, only if some sample has ``|p|`` below its blend speed,
    the law with the blend (``blend_always`` its variant), whose outputs replace the first
    pass's there. Where ``|p|`` is at or above the blend speed the blend's weight is 1
    with zero derivatives (docs/equations.md §6), so the two laws are the same formulas
    there; a sample's result depends on its own state only, never on which samples share
    its block.
    """
    ref = ref if ref is not None else [f"r[{j}]" for j in range(N_REF)]
    plain = _law_pass(f"{name}_plain" if blend else name,
                      control_law(accel_estimate, False, arrival), ref, False)
    if not blend:
        return plain
    blended = _law_pass(f"{name}_blend",
                        control_law(accel_estimate, True, arrival, blend_always), ref, True)
    args = "n, x, r, wv, cp, pl, dc, da, u"
    return (f"{plain}\n\n{blended}\n\n"
            f"static void __attribute__((noinline)) {name}(\n{_LAW_ARGS}\n{{\n"
            f"    {name}_plain({args});\n"
            "    double blends = 0.0;  /* does any sample's |p| lie below its blend speed? */\n"
            "    #pragma omp simd reduction(max:blends)\n"
            "    for (int64_t i = 0; i < n; i++) {\n"
            f"        blends = fmax(blends, {_BLEND_ACTS} ? 1.0 : 0.0);\n"
            "    }\n"
            f"    if (blends > 0.5) {{\n        {name}_blend({args});\n    }}\n}}")


#: C: the law's outputs for sample ``i`` as the tick's bookkeeping reads them.
LAW_OUTPUTS = ("double tau1 = u[2 * n + i], tau2 = u[3 * n + i], s1 = u[4 * n + i], "
               "s2 = u[5 * n + i], pn = u[6 * n + i], sat = u[7 * n + i], "
               "arr = u[8 * n + i];")


def step_function(alive: str) -> str:
    """C: ``wmr_substep``, one RK4 substep of every sample, the same in every kernel.

    Out of line, so that it compiles the same way in every kernel (see
    :func:`law_function`); ``alive`` is the accumulator row that stops a diverged sample.
    Two passes: the step with one sine and cosine (``plant_step_function(True)``) for every
    sample, kept where no stage turned more than ``MAX_STAGE_TURN_RAD``; then, only if some
    sample's stage did, the step with four (``plant_step_function()``) for those samples,
    from their state left as it was (the row ``wide_turn`` of ``u`` marks them). A sample's
    result depends on its own state only.
    """
    wide = f"u[{U_ROWS.index('wide_turn')} * n + i]"
    keep = [f"q[{j} * n + i] = (take > 0.5) ? qn{j} : q[{j} * n + i];" for j in range(5)]
    pad = "\n        "
    return f"""static void __attribute__((noinline)) wmr_substep(
    int64_t n, double h, const double *restrict wv, double *restrict q,
    double *restrict u, const double *restrict pl, const double *restrict dc,
    const double *restrict da, const double *restrict acc)
{{
    #pragma omp simd
    for (int64_t i = 0; i < n; i++) {{
        double qn0, qn1, qn2, qn3, qn4, turn;
        {_step_body(True)}
        const double live = {alive};
        /* a sample whose state is not finite is stopped by the tick's check either way */
        const double wide = (turn <= {MAX_STAGE_TURN_RAD!r}) ? 0.0 : 1.0;
        const double take = (live > 0.5 && wide < 0.5) ? 1.0 : 0.0;
        {pad.join(keep)}
        {wide} = (live > 0.5) ? wide : 0.0;
    }}
    double any_wide = 0.0;  /* a loop of its own: a reduction in the step's loop */
    #pragma omp simd reduction(max:any_wide)  /* would keep it from running in SIMD */
    for (int64_t i = 0; i < n; i++) {{
        any_wide = fmax(any_wide, {wide});
    }}
    if (any_wide > 0.5) {{
        #pragma omp simd
        for (int64_t i = 0; i < n; i++) {{
            double qn0, qn1, qn2, qn3, qn4;
            {_step_body(False)}
            const double take = {wide};
            {pad.join(keep)}
        }}
    }}
}}"""


#: C: substep ``j`` of control period ``k`` (calls :func:`step_function`'s ``wmr_substep``).
SUBSTEP_CALL = "wmr_substep(n, h, wave + 3 * (k * n_sub + j), q, u, pl, dc, da, acc);"


def _step_body(small_turn: bool) -> str:
    """C statements of one RK4 plant step for sample ``i``, from its CasADi function."""
    def dstage(col: int) -> list[str]:
        return [f"(dc[i] + da[i] * wv[{col}])", f"(dc[n + i] + da[n + i] * wv[{col}])"]

    step_in = [_soa("q", 5), ["u[i]", "u[n + i]"], dstage(0), dstage(1), dstage(2),
               _soa("pl", 5), ["h"]]
    step_out = [[f"qn{j}" for j in range(5)]] + ([["turn"]] if small_turn else [])
    return "\n            ".join(emit(plant_step_function(small_turn), step_in, step_out, "c",
                                      "b" if small_turn else "e"))


def _c_source(accel_estimate: str,
              accumulators: tuple[Accumulator, ...] = ACCUMULATORS, blend: bool = True,
              arrival: bool = True, blend_always: bool = False) -> str:
    """The kernel's C source for one law variant and accumulator declaration."""
    acc_rows = [f"acc[{j} * n + i]" for j in range(len(accumulators))]
    acc = dict(zip(accumulator_names(accumulators), acc_rows, strict=True))
    acc_body = "\n            ".join(emit_update(
        accumulators, acc_rows, list(SIGNAL_NAMES), [acc_rows[j] for j in updated(accumulators)],
        "c", "m"))
    trace = {f"tr_{name}": f"trace[(k * {len(TRACE_NAMES)} + {j}) * n + i]"
             for j, name in enumerate(TRACE_NAMES)}
    return _KERNEL_TEMPLATE.substitute(
        c_trig=C_TRIG,
        accel_estimate=control_law(accel_estimate, blend, arrival, blend_always).name(),
        n_ref=N_REF,
        law_function=law_function(accel_estimate, blend, arrival, blend_always=blend_always),
        law_outputs=LAW_OUTPUTS,
        step_function=step_function(acc["alive"]), substep_call=SUBSTEP_CALL,
        acc_body=acc_body, alive=acc["alive"],
        diverged_at=acc["diverged_at_s"], last_not_arrived=acc["last_not_arrived_s"],
        arrived_last=acc["arrived_last"], **trace)


#: ``-fno-tree-pre``: partial redundancy elimination turns the law's nested selects into
#: boolean phis GCC cannot vectorise; without it the law's loop runs in SIMD (1.5x faster).
#: ``-fschedule-insns -fsched-pressure``: instructions scheduled before register allocation,
#: minding register pressure (the law's loop spills): ~3 % faster camera kernel, the same
#: arithmetic (scheduling reorders instructions, never the operations of a value).
CFLAGS = ("-O3", "-march=native", "-mprefer-vector-width=512", "-ffast-math", "-fno-tree-pre",
          "-fschedule-insns", "-fsched-pressure", "-fopenmp-simd", "-fPIC", "-std=c99")
#: Linked separately and *without* -ffast-math: linking with it adds crtfastmath.o, which
#: switches the whole process to flush-to-zero / denormals-are-zero when the library loads.
LDFLAGS = ("-shared",)


#: Re-exported for callers of the simulator: see :mod:`wmr_opt.cbuild`.
cache_dir = cbuild.cache_dir
find_compiler = cbuild.find_compiler


@dataclass(frozen=True)
class CompiledKernel:
    """A loaded shared object exposing ``wmr_simulate``."""

    path: Path
    function: ctypes._CFuncPtr

    def __call__(self, *args: object) -> None:
        """Run ``wmr_simulate`` with ctypes arguments (the GIL is released meanwhile)."""
        self.function(*args)


@cache
def compiled_kernel(accel_estimate: str,
                    accumulators: tuple[Accumulator, ...] = ACCUMULATORS, blend: bool = True,
                    arrival: bool = True, blend_always: bool = False) -> CompiledKernel | None:
    """Compile (or load from the cache) the C kernel; None when no compiler is available.

    Parameters
    ----------
    accel_estimate : str
        Acceleration estimate of the law (see :class:`~wmr_opt.control.SMCConfig`).
    accumulators : tuple of Accumulator
        The accumulator declaration (rows of the ``acc`` array the kernel updates).
    blend, arrival, blend_always : bool
        Law variant: with the heading blend and the arrival mode, and the blend on for
        every sample (:func:`~wmr_opt.control.smc.control_law`).

    Returns
    -------
    CompiledKernel or None
        The loaded kernel, or None when no C compiler exists or the build failed.
    """
    source = _c_source(accel_estimate, accumulators, blend, arrival, blend_always)
    variant = control_law(accel_estimate, blend, arrival, blend_always).name()
    dp = ctypes.POINTER(ctypes.c_double)
    argtypes = [ctypes.c_int64, ctypes.c_int64, ctypes.c_int64, ctypes.c_double,
                dp, dp, dp, dp, dp, dp, dp, dp, dp, dp, dp]
    return build_kernel(source, f"wmr_kernel_{variant}", "wmr_simulate", argtypes)


def build_kernel(source: str, stem: str, symbol: str, argtypes: list
                 ) -> CompiledKernel | None:
    """Compile C ``source`` (or load it from the cache) and bind its function ``symbol``.

    Parameters
    ----------
    source : str
        The C source.
    stem : str
        Start of the cached shared object's file name.
    symbol : str
        The function to bind.
    argtypes : list
        Its ctypes argument types (it returns nothing).

    Returns
    -------
    CompiledKernel or None
        None when no C compiler exists or the build failed (logged).
    """
    target = cbuild.build_shared(source, stem, CFLAGS, LDFLAGS, "the simulation kernel")
    if target is None:
        logger.warning("the simulator uses its NumPy path")
        return None
    lib = ctypes.CDLL(str(target))
    fn = getattr(lib, symbol)
    fn.argtypes = argtypes
    fn.restype = None
    return CompiledKernel(target, fn)


def _np_source(accel_estimate: str, blend: bool = True, arrival: bool = True,
               blend_always: bool = False) -> str:
    step = plant_step_function()
    law_in = [[f"q[{j}]" for j in range(5)], [f"r[{j}]" for j in range(N_REF)],
              [f"cp[{j}]" for j in range(N_CPAR)], [f"pl[{j}]" for j in range(5)],
              ["dnow[0]", "dnow[1]"]]
    names = list(U_ROWS[:_LAW_ROWS])
    law_out = [[n] for n in names[:8]] + [[""], [names[8]]]
    # as the C kernel (law_function): the law without the blend, then with it where |p|
    # is below the blend speed
    lines = emit(control_law(accel_estimate, False, arrival), law_in, law_out, "numpy", "a",
                 reciprocals=True)
    if blend:
        blended = [[f"b_{n}"] for n in names[:8]] + [[""], [f"b_{names[8]}"]]
        lines += emit(control_law(accel_estimate, True, arrival, blend_always), law_in,
                      blended, "numpy", "c", reciprocals=True)
        speed = f"cp[{_BLEND_ROW}]"
        lines.append(f"on = ({speed} > 0.0) & (pn < {speed})")
        lines += [f"{n} = np.where(on, b_{n}, {n})" for n in names]
    body = "\n    ".join(lines)
    step_in = [[f"q[{j}]" for j in range(5)], ["u[0]", "u[1]"], ["d0[0]", "d0[1]"],
               ["dm[0]", "dm[1]"], ["d1[0]", "d1[1]"], [f"pl[{j}]" for j in range(5)], ["h"]]
    step_out = [[f"qn{j}" for j in range(5)]]
    sbody = "\n    ".join(emit(step, step_in, step_out, "numpy", "b"))
    return (f"def law(q, r, cp, pl, dnow):\n    {body}\n"
            f"    return u1, u2, tau1, tau2, s1, s2, pn, sat, arr\n\n"
            f"def step(q, u, d0, dm, d1, pl, h):\n    {sbody}\n"
            f"    return qn0, qn1, qn2, qn3, qn4\n")


@cache
def numpy_functions(accel_estimate: str, blend: bool = True, arrival: bool = True,
                    blend_always: bool = False) -> tuple:
    """The law and the plant step as NumPy functions generated from the same CasADi code.

    ``blend``, ``arrival`` and ``blend_always`` select the law variant, as for
    :func:`compiled_kernel`.
    """
    namespace: dict = {"np": np}
    code = compile(_np_source(accel_estimate, blend, arrival, blend_always),
                   f"<wmr_opt numpy kernel {accel_estimate}>", "exec")
    exec(code, namespace)  # noqa: S102 - our own generated source
    return namespace["law"], namespace["step"]


@cache
def numpy_accumulator_update(accumulators: tuple[Accumulator, ...] = ACCUMULATORS
                             ) -> Callable[[list[np.ndarray], list[np.ndarray]], tuple]:
    """The accumulator update as a NumPy function generated like the C kernel's.

    Parameters
    ----------
    accumulators : tuple of Accumulator
        The accumulator declaration.

    Returns
    -------
    callable
        ``update(acc, sig) -> values``: ``acc`` the previous rows (one array per
        accumulator), ``sig`` the signals of :data:`~wmr_opt.sim.accumulators.SIGNAL_NAMES`;
        ``values`` the new rows of the updated accumulators
        (:func:`~wmr_opt.sim.accumulators.updated`), arrays or scalars.
    """
    rows = updated(accumulators)
    body = "\n    ".join(emit_update(
        accumulators, [f"acc[{j}]" for j in range(len(accumulators))],
        [f"sig[{j}]" for j in range(len(SIGNAL_NAMES))], [f"new{j}" for j in rows],
        "numpy", "m"))
    source = (f"def update(acc, sig):\n    {body}\n"
              f"    return ({', '.join(f'new{j}' for j in rows)},)\n")
    namespace: dict = {"np": np}
    exec(compile(source, "<wmr_opt numpy accumulators>", "exec"), namespace)  # noqa: S102
    return namespace["update"]


def initial_accumulators(n: int, accumulators: tuple[Accumulator, ...] = ACCUMULATORS
                         ) -> np.ndarray:
    """Accumulator array of shape ``(len(accumulators), n)`` with its start values."""
    return start_values(n, accumulators)


def as_pointer(array: np.ndarray | None) -> ctypes._Pointer | None:
    """A ``double*`` to a C-contiguous float64 array (None stays None)."""
    if array is None:
        return None
    if array.dtype != np.float64 or not array.flags.c_contiguous:
        raise ValueError("kernel arrays must be C-contiguous float64")
    return array.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def aligned_copy(array: np.ndarray) -> np.ndarray:
    """A C-contiguous float64 copy of ``array`` whose data start on a 64-byte boundary."""
    src = np.asarray(array, dtype=np.float64)
    raw = np.empty(src.size + _ALIGN_BYTES // 8, dtype=np.float64)
    offset = (-raw.ctypes.data % _ALIGN_BYTES) // 8
    out = raw[offset:offset + src.size].reshape(src.shape)
    out[...] = src
    return out
