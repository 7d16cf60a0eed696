"""Tuning: gains that minimise a worst-case (or quantile) objective under limits.

The grid stage is a sweep; the best feasible grid point starts a Nelder-Mead refinement
in log-gain space (each evaluation is one batch over the box's vertices); the tuned gains
are then verified on the vertices and by Monte Carlo, and written to ``tuned.toml`` with
the box they were verified against, the verification results and a hash
(:mod:`wmr_opt.control.tuned`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.optimize import minimize

from wmr_opt.sim.metrics import CHATTER_METRIC
from wmr_opt.sim.scenario import Scenario
from wmr_opt.study.evaluate import evaluate_on_vertices

PENALTY = 1e3


def objective_value(metrics: dict[str, list], params: dict[str, Any]) -> dict[str, float]:
    """The tuning objective and the constraint excesses for one gain point's vertex results."""
    v = np.asarray(metrics[params["objective"]], dtype=float)
    v = np.where(np.isnan(v), np.inf, v)
    with np.errstate(invalid="ignore"):  # between two inf, linear interpolation gives NaN
        obj = float(np.quantile(v, params["quantile"])) if v.size else math.inf
    if math.isnan(obj):
        obj = math.inf  # the quantile lies among vertices that never settled / diverged
    peak = float(np.max(metrics["peak_wheel_torque_Nm"]))
    chat = float(np.max(metrics[CHATTER_METRIC]))
    diverged = bool(np.any(metrics["diverged"]))
    excess = 0.0
    if params["max_peak_torque_Nm"] > 0:
        excess += max(0.0, peak / params["max_peak_torque_Nm"] - 1.0)
    if params["max_torque_variation_Nm_per_s"] > 0:
        excess += max(0.0, chat / params["max_torque_variation_Nm_per_s"] - 1.0)
    feasible = (excess == 0.0) and not diverged and math.isfinite(obj)
    penalised = obj + PENALTY * excess + (1e6 if diverged or not math.isfinite(obj) else 0.0)
    return {"objective": obj, "peak_wheel_torque_Nm": peak, CHATTER_METRIC: chat,
            "diverged": diverged, "excess": excess, "feasible": feasible,
            "penalised": float(penalised)}


def best_grid_point(points: list[dict[str, Any]], params: dict[str, Any]) -> dict[str, Any]:
    """The grid point with the lowest penalised objective (feasible ones first)."""
    scored = [(objective_value(p["result"]["metrics"], params)["penalised"], j)
              for j, p in enumerate(points)]
    _, j = min(scored)
    return points[j]


def _to_z(gains: dict[str, Any], tune_phi: bool) -> np.ndarray:
    z = [math.log(gains["gamma"][0]), math.log(gains["rho"]), math.log(gains["eta"][0])]
    if tune_phi:
        phi = gains["boundary_layer"]
        z += [math.log(phi[0] if phi[0] > 0 else 0.005), math.log(phi[1] if phi[1] > 0
                                                                     else 0.01)]
    return np.array(z)


def _from_z(z: np.ndarray, base: dict[str, Any], tune_phi: bool) -> dict[str, Any]:
    g = dict(base)
    g["gamma"] = [float(math.exp(z[0]))] * 2
    g["rho"] = float(math.exp(z[1]))
    g["eta"] = [float(math.exp(z[2]))] * 2
    if tune_phi:
        g["boundary_layer"] = [float(math.exp(z[3])), float(math.exp(z[4]))]
    return g


def refine_point(scenario: Scenario, point: dict[str, Any], criteria: dict[str, float],
                 kind_params: dict[str, Any]) -> dict[str, Any]:
    """Nelder-Mead refinement from the best grid point; returns the tuned gains."""
    start = point["params"]["start"]
    tune_phi = kind_params["tune_boundary_layer"]
    history: list[float] = []
    cache: dict[tuple, float] = {}

    def f(z: np.ndarray) -> float:
        key = tuple(np.round(z, 12))
        if key not in cache:
            gains = _from_z(z, start, tune_phi)
            res = evaluate_on_vertices(scenario, [gains], criteria)[0]
            cache[key] = objective_value(res["metrics"], kind_params)["penalised"]
            history.append(cache[key])
        return cache[key]

    z0 = _to_z(start, tune_phi)
    if kind_params["refine_evaluations"] > 0:
        simplex = np.vstack([z0] + [z0 + 0.3 * np.eye(len(z0))[i] for i in range(len(z0))])
        res = minimize(f, z0, method="Nelder-Mead",
                       options={"maxfev": kind_params["refine_evaluations"],
                                "initial_simplex": simplex, "xatol": 1e-3, "fatol": 0.0})
        z_best = res.x if res.fun <= f(z0) else z0
    else:
        z_best = z0
    best = _from_z(z_best, start, tune_phi)
    final = evaluate_on_vertices(scenario, [best], criteria)[0]
    return {"start": start, "start_value": f(z0), "best": best,
            "value": objective_value(final["metrics"], kind_params),
            "history": history, "evaluations": len(history), "summary": final["summary"]}
