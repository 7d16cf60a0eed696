"""Gain sweeps: the grid of gain points, and the analysis of their worst cases."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from wmr_opt.sim.metrics import CHATTER_METRIC

#: The three objectives of the Pareto front (all minimised, worst case over vertices).
PARETO_AXES = ("max_error_m", "peak_wheel_torque_Nm", CHATTER_METRIC)


#: Keys of a grid point's parameters that are not gains: its scenario condition.
CONDITION_KEYS = ("conditions", "scenario")


def grid_points(params: dict[str, Any], conditions: list[dict[str, Any]] | None = None
                ) -> list[dict[str, Any]]:
    """The Cartesian product of the candidate gains, in a fixed order.

    With scenario ``conditions`` (:func:`wmr_opt.study.axes.conditions`), every gain point
    under every condition, the conditions outermost (so that a task's points mostly share
    one scenario); each point then also carries ``conditions`` (axis -> label) and
    ``scenario`` (the tables its condition replaces).
    """
    gains = []
    for gamma, rho, eta, phi, lim in itertools.product(
            params["gamma"], params["rho"], params["eta"], params["boundary_layer"],
            params["wheel_torque_limit_Nm"]):
        gains.append({"gamma": list(gamma), "rho": rho, "eta": list(eta),
                      "boundary_layer": list(phi), "wheel_torque_limit_Nm": lim})
    if not conditions:
        return gains
    return [{**g, "conditions": dict(c["conditions"]), "scenario": c["scenario"]}
            for c in conditions for g in gains]


def gains_of(params: dict[str, Any]) -> dict[str, Any]:
    """A grid point's gains: its parameters without its scenario condition."""
    return {k: v for k, v in params.items() if k not in CONDITION_KEYS}


def pareto_front(values: np.ndarray) -> np.ndarray:
    """Indices of the non-dominated rows of ``values`` (all columns minimised).

    Rows with a non-finite entry are never on the front.
    """
    v = np.asarray(values, dtype=float)
    ok = np.all(np.isfinite(v), axis=1)
    idx = np.flatnonzero(ok)
    front = []
    for i in idx:
        dominated = np.all(v[idx] <= v[i], axis=1) & np.any(v[idx] < v[i], axis=1)
        if not dominated.any():
            front.append(i)
    return np.array(front, dtype=int)


def analyse(points: list[dict[str, Any]]) -> dict[str, Any]:
    """Per gain point: worst and mean of each metric, pass/fail; and the Pareto front.

    ``points`` are dicts with ``params`` (the gains) and ``result``.
    """
    rows = []
    for p in points:
        s = p["result"]["summary"]
        rows.append({"gains": p["params"], "worst": s["worst"], "mean": s["mean"],
                     "passed": s["passed"], "failed_vertices": s["failed_samples"],
                     "vertices": s["samples"]})
    objectives = np.array([[r["worst"][a] for a in PARETO_AXES] for r in rows]) \
        if rows else np.zeros((0, 3))
    front = pareto_front(objectives) if rows else np.array([], dtype=int)
    for j, r in enumerate(rows):
        r["pareto"] = bool(j in set(front.tolist()))
    return {"points": rows, "pareto_axes": list(PARETO_AXES), "pareto": front.tolist(),
            "passed": sum(r["passed"] for r in rows), "total": len(rows)}
