"""Worst-case search inside the uncertainty box (differential evolution, vectorised).

The search variable is ``x = [m, I, r, b, d1, d2]`` (SI, N m) within the box; the
objective is one metric, maximised (minimised for lower-bound metrics). The initial
population contains the worst vertex and the worst Monte Carlo sample, so the search can
only improve on them. Each generation is one batch simulation.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.optimize import differential_evolution
from scipy.stats import qmc

from wmr_opt.model.params import PlantBatch
from wmr_opt.sim.metrics import LOWER_BOUND_METRICS
from wmr_opt.sim.scenario import Scenario
from wmr_opt.study.evaluate import controller_vector, metrics_lists, seed_of, simulate

X_NAMES = ("mass_kg", "yaw_inertia_kgm2", "wheel_radius_m", "half_track_m", "d1_Nm", "d2_Nm")


def box_bounds(scenario: Scenario) -> list[tuple[float, float]]:
    """Bounds of the search variables (degenerate intervals are widened by 1e-12)."""
    nom = scenario.nominal.as_vector()[:4]
    w = scenario.uncertainty.relative_half_widths[:4]
    dmax = scenario.uncertainty.d_max_Nm
    out = [(float(a * (1 - h)), float(a * (1 + h)) + 1e-12) for a, h in zip(nom, w,
                                                                            strict=True)]
    out += [(-float(d), float(d) + 1e-12) for d in dmax]
    return out


def x_from_sample(params: list[float], disturbance: list[float]) -> list[float]:
    """The search variable of a stored sample (parameters and constant disturbance)."""
    return [*params[:4], *disturbance]


def search_point(scenario: Scenario, point: dict[str, Any], criteria: dict[str, float],
                 kind_params: dict[str, Any]) -> dict[str, Any]:
    """Run the search; returns the worst point found, its value and the history."""
    p = point["params"]
    metric = p["metric"]
    sign = 1.0 if metric in LOWER_BOUND_METRICS else -1.0  # DE minimises sign * metric
    bounds = box_bounds(scenario)
    cp = controller_vector(scenario, p.get("gains"))
    iw = scenario.nominal.wheel_inertia_kgm2
    history: list[float] = []
    evaluations = [0]
    record = [False]

    def objective(x: np.ndarray) -> np.ndarray:
        xs = np.atleast_2d(x.T)  # (S, 6)
        params = np.column_stack([xs[:, :4], np.full(len(xs), iw)])
        res = simulate(scenario, PlantBatch(params, xs[:, 4:6].copy()),
                       np.tile(cp, (len(xs), 1)))
        evaluations[0] += len(xs)
        v = np.asarray(res.metrics[metric], dtype=float)
        if metric in LOWER_BOUND_METRICS:
            v = np.where(res.metrics["diverged"], -np.inf, v)
        v = np.where(np.isnan(v), -sign * np.inf, v)  # undefined: never the worst
        f = sign * v
        if record[0]:  # the worst value found so far, after each generation
            gen = float(sign * np.min(f))
            if history:
                gen = max(history[-1], gen) if sign < 0 else min(history[-1], gen)
            history.append(gen)
        return f

    seed = seed_of(point["id"])
    dim = len(bounds)
    pop = max(5, p["popsize"] * dim)
    lo = np.array([b[0] for b in bounds])
    hi = np.array([b[1] for b in bounds])
    init = qmc.scale(qmc.LatinHypercube(d=dim, seed=seed).random(pop), lo, hi)
    starts = [np.clip(np.asarray(s, dtype=float), lo, hi) for s in p["starts"]]
    for j, s in enumerate(starts[:pop]):
        init[j] = s
    # The starts' own values, for the report (not part of the search history).
    start_values = ([float(sign * f) for f in objective(np.array(starts).T)]
                    if starts else [])
    record[0] = True
    res = differential_evolution(objective, bounds, maxiter=p["maxiter"], init=init,
                                 seed=np.random.default_rng(seed), vectorized=True,
                                 updating="deferred", polish=False, tol=0.0, atol=0.0)
    best_x = [float(v) for v in res.x]
    final = simulate(scenario, PlantBatch(np.array([[*best_x[:4], iw]]),
                                          np.array([best_x[4:6]])), cp[None, :])
    value = float(final.metrics[metric][0])
    return {"metric": metric, "value": value, "x": dict(zip(X_NAMES, best_x, strict=True)),
            "metrics": metrics_lists(final), "evaluations": evaluations[0],
            "generations": int(res.nit), "history": history,
            "starts": [s.tolist() for s in starts], "start_values": start_values,
            "improved": bool(not start_values or (
                value > max(start_values) if sign < 0 else value < min(start_values))),
            "finite": bool(math.isfinite(value))}
