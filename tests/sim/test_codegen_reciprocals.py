"""Shared reciprocals in the generated code (``codegen.emit(..., reciprocals=True)``).

A denominator of two or more divisions is inverted once and its divisions multiply by the
reciprocal; the law's code so generated computes what the law does, to rounding.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import casadi as ca
import numpy as np

from wmr_opt.control.smc import control_law
from wmr_opt.sim.codegen import emit, shared_denominators
from wmr_opt.sim.scenario import load_scenario

PAPER = Path(__file__).resolve().parents[2] / "studies" / "paper.toml"


def _quotients() -> ca.Function:
    x = ca.SX.sym("x", 3)
    d = x[0] * x[0] + x[1] * x[1]  # a denominator twice, built twice (merged by cse)
    return ca.Function("q", [x], [x[2] / d, ca.sin(x[0]) / (x[0] * x[0] + x[1] * x[1]),
                                  x[1] / ca.sqrt(x[2])])


def _count(fn: ca.Function, op: int) -> int:
    return sum(fn.instruction_id(k) == op for k in range(fn.n_instructions()))


def test_a_denominator_of_two_divisions_is_inverted_once():
    fn = _quotients()
    merged = ca.Function("m", fn.sx_in(), ca.cse(fn.call(fn.sx_in())))
    assert len(shared_denominators(merged)) == 1
    assert len(shared_denominators(merged, min_uses=1)) == 2
    assert not shared_denominators(fn)  # not merged: two nodes of one value
    text = "\n".join(emit(fn, [["a[0]", "a[1]", "a[2]"]], [["b[0]"], ["b[1]"], ["b[2]"]],
                          "c", "w", reciprocals=True))
    assert len(re.findall(r"1\.0 / ", text)) == 1  # the one reciprocal
    assert len(re.findall(r" / ", text)) == 2  # it, and the division by sqrt(x2)
    plain = "\n".join(emit(fn, [["a[0]", "a[1]", "a[2]"]], [["b[0]"], ["b[1]"], ["b[2]"]],
                           "c", "w"))
    assert len(re.findall(r" / ", plain)) == 3  # without: as CasADi has it


def test_the_law_so_generated_computes_what_the_law_does_to_rounding():
    """NumPy code of the law with shared reciprocals against CasADi's own evaluation, at
    states around the heading blend (|p| above, inside and below the blend speed)."""
    law = control_law("nominal", True, False, True)
    sizes = [law.nnz_in(k) for k in range(law.n_in())]
    inputs = [[f"v{k}[{j}]" for j in range(size)] for k, size in enumerate(sizes)]
    body = emit(law, inputs, [[f"out[{k}]"] for k in range(law.n_out())], "numpy", "a",
                reciprocals=True)
    assert sum(" / " in line for line in body) < _count(law, ca.OP_DIV) - 10
    space: dict = {"np": np}
    exec("def law(v0, v1, v2, v3, v4, out):\n    " + "\n    ".join(body), space)  # noqa: S102

    sc = load_scenario(PAPER)
    sc = dataclasses.replace(sc, controller=dataclasses.replace(sc.controller,
                                                                boundary_layer=(0.02, 0.05)))
    rng = np.random.default_rng(5)
    n = 400
    scale = np.repeat([0.3, 0.03, 0.01, 0.0], n // 4)
    q = np.array([0.5, 0.3, 0.45, 0.2, 0.01])[:, None] + scale * rng.standard_normal((5, n))
    q[3] = np.abs(q[3])
    ref = np.tile(np.array([0.5, 0.1, 0.01, 0.0, 0.3, 0.05, -0.01, 0.0, 0.46, 0.02, 0.0,
                            0.0])[:, None], (1, n))
    ref[[1, 5]] *= scale / 0.3
    cp = np.tile(np.ravel(sc.controller_parameters())[:, None], (1, n))
    args = (q, ref, cp, np.ones((5, n)), np.full((2, n), 0.1))
    out: list = [None] * law.n_out()
    space["law"](*args, out)
    got = np.vstack([np.broadcast_to(np.asarray(v, dtype=float), (n,)) for v in out])
    want = np.vstack([np.asarray(v).ravel() for v in law.map(n)(*args)])
    assert np.any(got != want)  # rounded differently somewhere, by rounding only:
    rel = np.abs(got - want) / np.maximum(1.0, np.abs(want))
    moving = scale > 0  # |p| above, inside and at the lower end of the blend
    assert np.max(rel[:, moving]) <= 1e-12
    # p = 0 exactly: the guard rescales p to p_min = 1 mm/s, and Psi'' divides by |P|^2 =
    # 1e-6 m^2/s^2, so an ulp of a quotient there moves u2 by about 1e6 ulp
    assert np.max(rel[:, ~moving]) <= 1e-12 / sc.controller.p_min_mps

