"""Gain sweeps: the grid of gain points, and the analysis of their worst cases."""

from __future__ import annotations

import itertools
import json
import math
from typing import Any

import numpy as np

from wmr_opt.sim.metrics import CHATTER_METRIC
from wmr_opt.study.evaluate import sample_failures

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


def _fronts(rows: list[dict[str, Any]]) -> list[int]:
    """Indices of the rows on the Pareto front of their own condition (all rows: one)."""
    groups: dict[str, list[int]] = {}
    for j, r in enumerate(rows):
        groups.setdefault(json.dumps(r.get("conditions", {}), sort_keys=True), []).append(j)
    front: list[int] = []
    for members in groups.values():
        objectives = np.array([[rows[j]["worst"][a] for a in PARETO_AXES] for j in members])
        front.extend(members[k] for k in pareto_front(objectives).tolist())
    return sorted(front)


def analyse(points: list[dict[str, Any]], axes: dict[str, dict[str, Any]] | None = None,
            criteria: dict[str, float] | None = None) -> dict[str, Any]:
    """Per gain point: worst and mean of each metric, pass/fail; and the Pareto front.

    ``points`` are dicts with ``params`` (the gains, and any scenario condition) and
    ``result``. With scenario ``axes`` (the resolved spec's ``sweep.axes``) each row also
    has its ``conditions`` and, per criterion, whether it holds at every vertex; the Pareto
    front is taken within each condition, and :func:`conditions_analysis` is added under
    ``"conditions"``.
    """
    rows = []
    for p in points:
        s = p["result"]["summary"]
        row = {"gains": gains_of(p["params"]), "worst": s["worst"], "mean": s["mean"],
               "passed": s["passed"], "failed_vertices": s["failed_samples"],
               "vertices": s["samples"]}
        if axes:
            row["conditions"] = dict(p["params"].get("conditions", {}))
            row["criteria_met"] = criteria_met(p["result"]["metrics"], criteria or {})
        rows.append(row)
    front = np.array(_fronts(rows), dtype=int) if rows else np.array([], dtype=int)
    on_front = set(front.tolist())
    for j, r in enumerate(rows):
        r["pareto"] = bool(j in on_front)
    out = {"points": rows, "pareto_axes": list(PARETO_AXES), "pareto": front.tolist(),
           "passed": sum(r["passed"] for r in rows), "total": len(rows)}
    if axes:
        out["axes"] = {name: {"keys": a["keys"], "unit": a["unit"], "labels": a["labels"]}
                       for name, a in axes.items()}
        out["conditions"] = conditions_analysis(rows, axes, criteria or {})
    return out


def criteria_met(metrics: dict[str, list], criteria: dict[str, float]) -> dict[str, bool]:
    """Per criterion: whether it holds at every vertex (a diverged vertex fails all)."""
    arrays = {k: np.asarray(v) for k, v in metrics.items()}
    return {name: not bool(sample_failures(arrays, {name: bound}).any())
            for name, bound in criteria.items()}


def _gain_key(gains: dict[str, Any]) -> str:
    return json.dumps(gains, sort_keys=True)


def conditions_analysis(rows: list[dict[str, Any]], axes: dict[str, dict[str, Any]],
                        criteria: dict[str, float]) -> dict[str, Any]:
    """Per scenario condition: which gain points meet each criterion at every vertex.

    Returns
    -------
    dict
        ``table``: one entry per condition (in the axes' order) with ``conditions``,
        ``points``, ``passed`` (gain points meeting every criterion), ``criteria``
        (criterion -> gain points meeting it) and ``best`` (row index of the lowest worst
        max error, passing points first; None without points); ``robust``: the gains
        that pass under every condition, and ``robust_passed`` their count.
    """
    names = list(axes)
    table = []
    for combo in itertools.product(*(axes[n]["labels"] for n in names)):
        cond = dict(zip(names, combo, strict=True))
        members = [j for j, r in enumerate(rows) if r.get("conditions") == cond]
        best = min(members, key=lambda j: (not rows[j]["passed"],
                                           _finite(rows[j]["worst"]["max_error_m"])),
                   default=None)
        table.append({"conditions": cond, "points": len(members),
                      "passed": sum(rows[j]["passed"] for j in members),
                      "criteria": {c: sum(rows[j]["criteria_met"][c] for j in members)
                                   for c in criteria},
                      "best": best})
    by_gains: dict[str, list[bool]] = {}
    gains: dict[str, dict[str, Any]] = {}
    for r in rows:
        k = _gain_key(r["gains"])
        by_gains.setdefault(k, []).append(r["passed"])
        gains[k] = r["gains"]
    complete = len(table)
    robust = [gains[k] for k, v in by_gains.items() if len(v) == complete and all(v)]
    return {"table": table, "robust": robust, "robust_passed": len(robust),
            "gain_points": len(by_gains)}


def _finite(value: float) -> float:
    return value if value is not None and math.isfinite(value) else math.inf
