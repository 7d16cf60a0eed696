"""Straight-line code from a CasADi SX function, for C (SIMD over a batch) and NumPy.

CasADi's own code generator emits a scalar function per call; to vectorise across a
batch we need the loop over samples *innermost*, around straight-line code. This module
walks the function's instruction list (``Function.instruction_id`` and friends) and emits
that straight-line code, with each input and output nonzero mapped to an expression the
caller chooses (e.g. ``state[2*n + i]`` in C, or an array in NumPy). The same instruction
list feeds both back ends, so the C kernel and the NumPy path compute the same formulas.
"""

from __future__ import annotations

import math

import casadi as ca

_C_BINARY = {ca.OP_ADD: "+", ca.OP_SUB: "-", ca.OP_MUL: "*", ca.OP_DIV: "/"}
_C_COMPARE = {ca.OP_LT: "<", ca.OP_LE: "<=", ca.OP_EQ: "==", ca.OP_NE: "!="}
_C_UNARY = {ca.OP_EXP: "exp", ca.OP_LOG: "log", ca.OP_SQRT: "sqrt", ca.OP_SIN: "sin",
            ca.OP_COS: "cos", ca.OP_TAN: "tan", ca.OP_ASIN: "asin", ca.OP_ACOS: "acos",
            ca.OP_ATAN: "atan", ca.OP_FLOOR: "floor", ca.OP_CEIL: "ceil", ca.OP_FABS: "fabs",
            ca.OP_SINH: "sinh", ca.OP_COSH: "cosh", ca.OP_TANH: "tanh", ca.OP_ERF: "erf"}
_C_FUNC2 = {ca.OP_ATAN2: "atan2", ca.OP_FMIN: "fmin", ca.OP_FMAX: "fmax", ca.OP_POW: "pow",
            ca.OP_CONSTPOW: "pow", ca.OP_COPYSIGN: "copysign", ca.OP_FMOD: "fmod",
            ca.OP_HYPOT: "hypot"}
_NP_UNARY = {ca.OP_EXP: "np.exp", ca.OP_LOG: "np.log", ca.OP_SQRT: "np.sqrt",
             ca.OP_SIN: "np.sin", ca.OP_COS: "np.cos", ca.OP_TAN: "np.tan",
             ca.OP_ASIN: "np.arcsin", ca.OP_ACOS: "np.arccos", ca.OP_ATAN: "np.arctan",
             ca.OP_FLOOR: "np.floor", ca.OP_CEIL: "np.ceil", ca.OP_FABS: "np.abs",
             ca.OP_SINH: "np.sinh", ca.OP_COSH: "np.cosh", ca.OP_TANH: "np.tanh",
             ca.OP_SIGN: "np.sign"}
_NP_FUNC2 = {ca.OP_ATAN2: "np.arctan2", ca.OP_FMIN: "np.fmin", ca.OP_FMAX: "np.fmax",
             ca.OP_POW: "np.power", ca.OP_CONSTPOW: "np.power",
             ca.OP_COPYSIGN: "np.copysign", ca.OP_FMOD: "np.fmod", ca.OP_HYPOT: "np.hypot"}


#: C: ``wmr_sin`` / ``wmr_cos``, the sine and cosine of the generated code, inline and
#: branch-free so that they vectorise in any loop (include before the code :func:`emit`
#: writes). The argument is reduced by ``k = rint(x 2/pi)`` with pi/2 in three parts
#: (``fma``: the reduced argument is good to about ``|k| 1e-49``), then fdlibm's
#: minimax polynomials of sine and cosine on [-pi/4, pi/4] and the quadrant ``k mod 4``.
#: Within a few ulp of libm for ``|x|`` up to about 1e9 (tested); NaN for a NaN or an
#: infinite argument. Both functions of one argument, after inlining, share every
#: operation but the last selects (the compiler removes the repeats). ``wmr_atan2``, the
#: four-quadrant arc tangent, likewise: ``atan(a / b)`` of ``a = min(|x|, |y|)``,
#: ``b = max(|x|, |y|)`` on fdlibm's three ranges of [0, 1] in one division (its reduced
#: arguments exact there) and fdlibm's polynomial, then the octant; within 2 ulp of libm
#: (tested), libm's values at the signed zeros, NaN for two infinite arguments.
C_TRIG = r"""
static inline __attribute__((always_inline)) void wmr_sincos_parts(double x, double *s, double *c)
{
    const double k = rint(x * 0.6366197723675814);
    double r = fma(-k, 1.5707963267948966, x);
    r = fma(-k, 6.123233995736766e-17, r);
    r = fma(-k, -1.4973849048591698e-33, r);
    const double z = r * r;
    const double ps = -1.66666666666666324348e-01 + z * (8.33333333332248946124e-03
        + z * (-1.98412698298579493134e-04 + z * (2.75573137070700676789e-06
        + z * (-2.50507602534068634195e-08 + z * 1.58969099521155010221e-10))));
    const double pc = 4.16666666666666019037e-02 + z * (-1.38888888888741095749e-03
        + z * (2.48015872894767294178e-05 + z * (-2.75573143513906633035e-07
        + z * (2.08757232129817482790e-09 + z * -1.13596475577881948265e-11))));
    const double sr = fma(r * z, ps, r);
    const double cr = fma(z * z, pc, 1.0 - 0.5 * z);
    const double q = k - 4.0 * floor(0.25 * k);  /* the quadrant, 0 .. 3 */
    const double a = (q == 1.0 || q == 3.0) ? cr : sr;  /* sine up to sign */
    const double b = (q == 1.0 || q == 3.0) ? sr : cr;  /* cosine up to sign */
    *s = (q >= 2.0) ? -a : a;
    *c = (q == 1.0 || q == 2.0) ? -b : b;
}

static inline __attribute__((always_inline)) double wmr_sin(double x)
{
    double s, c;
    wmr_sincos_parts(x, &s, &c);
    return s;
}

static inline __attribute__((always_inline)) double wmr_cos(double x)
{
    double s, c;
    wmr_sincos_parts(x, &s, &c);
    return c;
}

static inline __attribute__((always_inline)) double wmr_atan2(double y, double x)
{
    const double ax = fabs(x), ay = fabs(y);
    const int swap = ay > ax;
    const double a = swap ? ax : ay, b = swap ? ay : ax;  /* atan(a / b) in [0, pi/4] */
    /* fdlibm's ranges of a / b: [0, 7/16], (7/16, 11/16), [11/16, 1]; the reduced
       argument in one division, 2a - b and a - b exact there (Sterbenz) */
    const int r0 = a <= 0.4375 * b, r1 = a < 0.6875 * b;
    const double num = r0 ? a : (r1 ? 2.0 * a - b : a - b);
    const double den = r0 ? ((b > 0.0) ? b : 1.0) : (r1 ? 2.0 * b + a : a + b);
    const double t = num / den;
    const double z = t * t, w = z * z;
    const double s1 = z * (3.33333333333329318027e-01 + w * (1.42857142725034663711e-01
        + w * (9.09088713343650656196e-02 + w * (6.66107313738753120669e-02
        + w * (4.97687799461593236017e-02 + w * 1.62858201153657823623e-02)))));
    const double s2 = w * (-1.99999999998764832476e-01 + w * (-1.11111104054623557880e-01
        + w * (-7.69187620504482999495e-02 + w * (-5.83357013379057348645e-02
        + w * -3.65315727442169155270e-02))));
    const double p = t * (s1 + s2);
    const double hi = r1 ? 4.63647609000806093515e-01 : 7.85398163397448278999e-01;
    const double lo = r1 ? 2.26987774529616870924e-17 : 3.06161699786838301793e-17;
    const double r = r0 ? t - p : hi - ((p - lo) - t);
    const double u = swap ? 1.57079632679489655800e+00 - (r - 6.12323399573676603587e-17) : r;
    const union { double d; uint64_t b; } xs = {x};  /* the sign of x, of a zero too */
    const double v = (xs.b >> 63) ? 3.14159265358979311600e+00 - (u - 1.22464679914735317720e-16)
                                  : u;
    return copysign(v, y);
}
"""


#: Pseudo-operation of :func:`emit` with ``ssa=True``: ``c ? a : b`` (not a CasADi code).
_SELECT = -1


class UnsupportedOperationError(RuntimeError):
    """The function uses a CasADi operation this generator does not translate."""


def _c_const(value: float) -> str:
    if math.isnan(value):
        return "NAN"
    if math.isinf(value):
        return "INFINITY" if value > 0 else "(-INFINITY)"
    return repr(float(value))


def _np_const(value: float) -> str:
    if math.isnan(value):
        return "np.nan"
    if math.isinf(value):
        return "np.inf" if value > 0 else "(-np.inf)"
    return repr(float(value))


def _expression(fn: ca.Function, k: int, op: int, a: list[str], c: bool) -> str:
    """Source of instruction ``k`` (operation ``op`` on the operands ``a``)."""
    if op == ca.OP_CONST:
        value = fn.instruction_constant(k)
        return _c_const(value) if c else _np_const(value)
    if op == ca.OP_ASSIGN:
        return a[0]
    if op in _C_BINARY:
        return f"{a[0]} {_C_BINARY[op]} {a[1]}"
    if op == ca.OP_NEG:
        return f"-{a[0]}"
    if op == ca.OP_SQ:
        return f"{a[0]} * {a[0]}"
    if op == ca.OP_TWICE:
        return f"2.0 * {a[0]}"
    if op == ca.OP_INV:
        return f"1.0 / {a[0]}"
    if op in _C_COMPARE:
        sym = _C_COMPARE[op]
        return f"(double)({a[0]} {sym} {a[1]})" if c else \
            f"np.asarray({a[0]} {sym} {a[1]}, dtype=float)"
    if op == ca.OP_NOT:
        return f"(double)(!({a[0]}))" if c else f"np.asarray({a[0]} == 0, dtype=float)"
    if op == ca.OP_AND:
        return f"(double)(({a[0]} != 0) && ({a[1]} != 0))" if c else \
            f"np.asarray(({a[0]} != 0) & ({a[1]} != 0), dtype=float)"
    if op == ca.OP_OR:
        return f"(double)(({a[0]} != 0) || ({a[1]} != 0))" if c else \
            f"np.asarray(({a[0]} != 0) | ({a[1]} != 0), dtype=float)"
    if op == ca.OP_IF_ELSE_ZERO:
        return f"(({a[0]} != 0) ? {a[1]} : 0.0)" if c else \
            f"np.where({a[0]} != 0, {a[1]}, 0.0)"
    if op == _SELECT:
        return f"(({a[0]} != 0) ? {a[1]} : {a[2]})" if c else \
            f"np.where({a[0]} != 0, {a[1]}, {a[2]})"
    if op == ca.OP_SIGN:
        return f"(double)(({a[0]} > 0) - ({a[0]} < 0))" if c else f"np.sign({a[0]})"
    if c and op in (ca.OP_SIN, ca.OP_COS):
        # Inline, branch-free sine and cosine (:data:`C_TRIG`): libm's would be fused into
        # sincos(), which does not vectorise, and libmvec's are calls that spill the loop's
        # vector registers; the two of one argument share their reduction after inlining.
        return f"{'wmr_sin' if op == ca.OP_SIN else 'wmr_cos'}({a[0]})"
    if c and op == ca.OP_ATAN2:
        # Inline and branch-free (:data:`C_TRIG`): libmvec's atan2 is a call, around
        # which the law's loop spills its vector registers.
        return f"wmr_atan2({a[0]}, {a[1]})"
    if c and op in _C_UNARY:
        return f"{_C_UNARY[op]}({a[0]})"
    if not c and op in _NP_UNARY:
        return f"{_NP_UNARY[op]}({a[0]})"
    if c and op in _C_FUNC2:
        return f"{_C_FUNC2[op]}({a[0]}, {a[1]})"
    if not c and op in _NP_FUNC2:
        return f"{_NP_FUNC2[op]}({a[0]}, {a[1]})"
    raise UnsupportedOperationError(f"{fn.name()}: CasADi operation {op} "
                                    "is not supported by the code generator")


def shared_denominators(fn: ca.Function, min_uses: int = 2) -> set[int]:
    """Instructions of ``fn`` whose value is the denominator of ``min_uses`` or more divisions.

    Symbolic differentiation divides by the same quantity many times (the law's heading
    derivatives six times by ``|P|^2``); the C compiler merges such divisions into one
    reciprocal only within one basic block, which the law's selects break up. Values are
    told apart by the instruction that computes them, so repeated subexpressions must be
    merged first (``casadi.cse``) for their divisions to count together.
    """
    slot: dict[int, int] = {}  # work slot -> instruction that wrote it last
    uses: dict[int, int] = {}
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        if op == ca.OP_OUTPUT:
            continue
        if op == ca.OP_DIV:
            den = slot[fn.instruction_input(k)[1]]
            uses[den] = uses.get(den, 0) + 1
        slot[fn.instruction_output(k)[0]] = k
    return {k for k, n in uses.items() if n >= min_uses}


def emit(fn: ca.Function, inputs: list[list[str]], outputs: list[list[str]], lang: str,
         prefix: str = "w", *, ssa: bool = False, reciprocals: bool = False) -> list[str]:
    """Straight-line statements evaluating ``fn``.

    Parameters
    ----------
    fn : casadi.Function
        An SX function (``fn.is_a("SXFunction")``) with dense inputs and outputs.
    inputs : list of list of str
        For each input, one source expression per nonzero.
    outputs : list of list of str
        For each output, one assignable target per nonzero (``None``-like empty string
        to skip a nonzero).
    lang : {"c", "numpy"}
        Target language.
    prefix : str
        Prefix of the work variables (``w0``, ``w1``, ...).
    ssa : bool
        False: one statement per instruction on CasADi's (reused) work variables. True:
        one variable per instruction, every input read before any output is written (so
        outputs may be the inputs' own storage, for updates in place), each ``if_else``
        (``if_else_zero(c, a) + if_else_zero(!c, b)`` in SX) emitted as one select
        ``c ? a : b``, and instructions no output needs dropped.
    reciprocals : bool
        With ``ssa=False``: repeated subexpressions are merged (``casadi.cse``; the same
        values), then each denominator of two or more divisions
        (:func:`shared_denominators`) is inverted once, where it is computed, and its
        divisions become multiplications, ``x / d -> x * (1 / d)`` (each such quotient may
        round differently by about an ulp; one vector division costs several
        multiplications).

    Returns
    -------
    list of str
        Statements; for C, the first declares the work variables.
    """
    if not fn.is_a("SXFunction"):
        raise UnsupportedOperationError(f"{fn.name()}: expected an SX function")
    for k in range(fn.n_in()):
        if fn.nnz_in(k) != len(inputs[k]):
            raise ValueError(f"{fn.name()}: input {k} has {fn.nnz_in(k)} nonzeros, "
                             f"got {len(inputs[k])} expressions")
    c = lang == "c"
    if ssa:
        return _emit_ssa(fn, inputs, outputs, c, prefix)
    if reciprocals:  # repeated subexpressions merged first, so that their divisions count
        fn = ca.Function(fn.name(), fn.sx_in(), ca.cse(fn.call(fn.sx_in())), fn.name_in(),
                         fn.name_out())
    shared = shared_denominators(fn) if reciprocals else set()
    w, end = prefix, ";" if c else ""
    lines: list[str] = []
    if c:
        work = [f"{prefix}{j}" for j in range(fn.sz_w())]
        work += [f"{prefix}r{k}" for k in sorted(shared)]
        lines.append("double " + ", ".join(work) + ";")
    slot: dict[int, int] = {}  # work slot -> instruction that wrote it last
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        args = fn.instruction_input(k)
        res = fn.instruction_output(k)
        a = [f"{w}{j}" for j in args]
        if op == ca.OP_INPUT:
            expr = inputs[args[0]][args[1]]
        elif op == ca.OP_OUTPUT:
            target = outputs[res[0]][res[1]]
            if target:
                lines.append(f"{target} = {a[0]}{end}")
            continue
        elif op == ca.OP_DIV and slot[args[1]] in shared:
            expr = f"{a[0]} * {w}r{slot[args[1]]}"
        else:
            expr = _expression(fn, k, op, a, c)
        lines.append(f"{w}{res[0]} = {expr}{end}")
        slot[res[0]] = k
        if k in shared:  # the reciprocal of a shared denominator, where it is computed
            lines.append(f"{w}r{k} = 1.0 / {w}{res[0]}{end}")
    return lines


def _emit_ssa(fn: ca.Function, inputs: list[list[str]], outputs: list[list[str]], c: bool,
              prefix: str) -> list[str]:
    """``emit(..., ssa=True)``: see :func:`emit`."""
    slot: dict[int, str] = {}  # CasADi work slot -> variable holding it now
    defs: dict[str, tuple[int, list[str], int]] = {}  # variable -> (op, operands, k)
    order: list[str] = []
    stores: list[tuple[str, str]] = []
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        args = fn.instruction_input(k)
        res = fn.instruction_output(k)
        if op == ca.OP_OUTPUT:
            target = outputs[res[0]][res[1]]
            if target:
                stores.append((target, slot[args[0]]))
            continue
        var = f"{prefix}{k}"
        if op == ca.OP_INPUT:
            operands = [inputs[args[0]][args[1]]]
        else:
            operands = [slot[j] for j in args]
        if op == ca.OP_ADD:
            operands, op = _fused_select(defs, operands, op)
        defs[var] = (op, operands, k)
        slot[res[0]] = var
        order.append(var)
    needed = {src for _, src in stores}
    for var in reversed(order):
        op, operands, _ = defs[var]
        if var in needed and op != ca.OP_INPUT:
            needed.update(operands)
    kept = [v for v in order if v in needed]
    # reads first, then the arithmetic, then the writes: outputs may alias inputs
    kept.sort(key=lambda v: defs[v][0] != ca.OP_INPUT)
    end = ";" if c else ""
    lines = ["double " + ", ".join(kept) + ";"] if c and kept else []
    masks = set() if c else _select_masks(defs, kept)
    for var in kept:
        op, operands, k = defs[var]
        if op == ca.OP_INPUT:
            expr = operands[0]
        elif var in masks:  # NumPy: a comparison only selects use stays boolean
            expr = f"{operands[0]} {_C_COMPARE[op]} {operands[1]}"
        elif op == _SELECT and operands[0] in masks:
            expr = f"np.where({operands[0]}, {operands[1]}, {operands[2]})"
        else:
            expr = _expression(fn, k, op, operands, c)
        lines.append(f"{var} = {expr}{end}")
    lines.extend(f"{target} = {src}{end}" for target, src in stores)
    return lines


def _fused_select(defs: dict[str, tuple[int, list[str], int]], operands: list[str],
                  op: int) -> tuple[list[str], int]:
    """``if_else_zero(c, a) + if_else_zero(!c, b)`` as ``select(c, a, b)``; else unchanged."""
    for first, second in (operands, operands[::-1]):
        d1, d2 = defs.get(first), defs.get(second)
        if not (d1 and d2 and d1[0] == d2[0] == ca.OP_IF_ELSE_ZERO):
            continue
        negated = defs.get(d2[1][0])
        if negated and negated[0] == ca.OP_NOT and negated[1] == [d1[1][0]]:
            return [d1[1][0], d1[1][1], d2[1][1]], _SELECT
    return operands, op


def _select_masks(defs: dict[str, tuple[int, list[str], int]], kept: list[str]) -> set[str]:
    """Comparisons used only as the condition of selects (NumPy keeps them boolean)."""
    other_use: set[str] = set()
    select_cond: set[str] = set()
    for var in kept:
        op, operands, _ = defs[var]
        if op == ca.OP_INPUT:
            continue
        if op == _SELECT:
            select_cond.add(operands[0])
            other_use.update(operands[1:])
        else:
            other_use.update(operands)
    return {v for v in select_cond - other_use if defs[v][0] in _C_COMPARE}
