"""The analysis of one loop as plain, JSON-ready data (units in the key names).

:func:`analyze` linearises the loop at the scenario's own plant and at every corner of
the box, reports the dominant poles and margins of both and, unless told not to, the
borders at the required gain margin (largest latency, smallest boundary layer, largest
gain scale) with the corner that limits each.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np

from wmr_opt.analysis.border import (
    Border,
    largest_gain_scale,
    largest_latency,
    rank_vertices,
    smallest_layer_scale,
    vertex_plants,
)
from wmr_opt.analysis.linearize import PATH_STATE_NAMES, LinearLoop, check_analysable
from wmr_opt.analysis.margins import loop_margins
from wmr_opt.analysis.problem import LoopProblem
from wmr_opt.config import json_ready
from wmr_opt.model.params import PARAMETER_NAMES

logger = logging.getLogger(__name__)


def surface_rates(problem: LoopProblem) -> dict[str, float]:
    """The per-surface picture: ``lambda_i = b_i eta_i d_i,max / Phi_i`` and ``lambda_i T``.

    Inside the boundary layer, at the steady state (where ``fp = h = 0``), each surface
    alone is a first-order loop of rate ``lambda_i`` [1/s] (nominal ``b_i``); with one
    frame of delay it is stable for ``lambda_i T < 1`` — not a verdict on the coupled loop.
    """
    c, nom, T = problem.controller, problem.nominal, problem.timing.period_s
    lam1 = nom.b1 * c.eta[0] * c.d_max_Nm[0] / c.boundary_layer[0]
    lam2 = nom.b2 * c.eta[1] * c.d_max_Nm[1] / c.boundary_layer[1]
    return {"lambda1_1ps": lam1, "lambda2_1ps": lam2, "lambda1_T": lam1 * T,
            "lambda2_T": lam2 * T}


def loop_report(loop: LinearLoop, poles: int = 4) -> dict[str, Any]:
    """Steady state, dominant poles and margins of one linearised loop (a plain dict).

    Parameters
    ----------
    loop : LinearLoop
        The loop.
    poles : int
        How many dominant poles to list.
    """
    m = loop_margins(loop)
    return {
        "stable": m.stable, "spectral_radius": m.spectral_radius,
        "dominant_poles": m.dominant_poles(loop.timing.period_s, poles),
        "gain_margin": m.gain_margin, "lower_gain_margin": m.lower_gain_margin,
        "phase_margin_deg": m.phase_margin_deg, "crossover_radps": m.crossover_radps,
        "steady_state": dict(zip(PATH_STATE_NAMES, loop.steady_state.tolist(), strict=True)),
        "steady_torque_Nm": loop.steady_input_Nm.tolist(),
        "steady_surfaces": {"s1_mps": loop.law_outputs["s1_mps"],
                            "s2_radps": loop.law_outputs["s2_radps"]},
    }


def _border_dict(border: Border, name: str, plants: Any) -> dict[str, Any]:
    window = {"window_start_s": border.window_start} if name == "latency_s" else {}
    return {name: border.value, **window, "vertex": border.vertex, "bracketed": border.bracketed,
            "vertex_params": dict(zip(PARAMETER_NAMES, plants.params[border.vertex].tolist(),
                                      strict=True)),
            "vertex_disturbance_Nm": plants.disturbance_Nm[border.vertex].tolist()}


def borders(problem: LoopProblem, required: float, start_vertex: int) -> dict[str, Any]:
    """Largest latency, smallest boundary layer and largest gain scale at ``required``.

    Parameters
    ----------
    problem : LoopProblem
        The loop (its latency, layers and gains are the search's starting point).
    required : float
        The gain margin to keep at every corner.
    start_vertex : int
        The corner to search first (the worst one).
    """
    plants = vertex_plants(problem)
    lat = largest_latency(problem, required, start_vertex=start_vertex)
    layer = smallest_layer_scale(problem, required, start_vertex=start_vertex)
    gains = largest_gain_scale(problem, required, start_vertex=start_vertex)
    layer_out = _border_dict(layer, "scale", plants)
    layer_out["boundary_layer"] = [layer.value * b for b in problem.controller.boundary_layer]
    gain_out = _border_dict(gains, "scale", plants)
    gain_out["scaled"] = ["gamma", "rho", "eta"]
    return {"required_gain_margin": required,
            "largest_latency": _border_dict(lat, "latency_s", plants),
            "smallest_boundary_layer": layer_out, "largest_gain_scale": gain_out}


def analyze(problem: LoopProblem, plant: np.ndarray, disturbance_Nm: np.ndarray,
            required_gain_margin: float = 2.0, with_borders: bool = True) -> dict[str, Any]:
    """The whole analysis of the loop, JSON-ready (see the module docstring).

    Parameters
    ----------
    problem : LoopProblem
        The loop.
    plant : numpy.ndarray
        (5,) the scenario's own plant parameters (SI).
    disturbance_Nm : numpy.ndarray
        (2,) the scenario's constant disturbance [N m].
    required_gain_margin : float
        The gain margin the borders keep.
    with_borders : bool
        Whether to search the borders (the slow part).

    Returns
    -------
    dict
        ``timing``, ``motion``, ``surface_rates``, ``scenario_plant``, ``worst_vertex``,
        ``borders`` (if asked), ``elapsed_s``; non-finite numbers as None.
    """
    start = time.perf_counter()
    check_analysable(problem.cpar, problem.motion)
    t = problem.timing
    out: dict[str, Any] = {
        "timing": {"period_s": t.period_s, "latency_s": t.latency_s, "predict": t.predict,
                   "whole_periods": t.whole_periods, "fraction_s": t.fraction_s},
        "motion": {"speed_mps": problem.motion.speed_mps,
                   "curvature_1pm": problem.motion.curvature_1pm,
                   "yaw_rate_radps": problem.motion.yaw_rate_radps},
        "surface_rates": surface_rates(problem),
        "scenario_plant": loop_report(problem.linearize(np.asarray(plant, float),
                                                        np.asarray(disturbance_Nm, float))),
    }
    ranks = rank_vertices(problem)
    worst = ranks[0]
    plants = vertex_plants(problem)
    out["worst_vertex"] = {
        "index": worst.index, "corners": len(plants),
        "params": dict(zip(PARAMETER_NAMES, plants.params[worst.index].tolist(), strict=True)),
        "disturbance_Nm": plants.disturbance_Nm[worst.index].tolist(),
        "stable_corners": sum(r.spectral_radius < 1.0 for r in ranks),
        **loop_report(problem.linearize(plants.params[worst.index],
                                        plants.disturbance_Nm[worst.index])),
    }
    if with_borders:
        out["borders"] = borders(problem, required_gain_margin, worst.index)
    out["elapsed_s"] = time.perf_counter() - start
    logger.info("loop analysis took %.2f s", out["elapsed_s"])
    return json_ready(out)
