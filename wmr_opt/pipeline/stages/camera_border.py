"""The predicted stability border of the camera-loop stage, beside its simulated sweep.

For every camera rate of the sweep and every boundary layer > 0 of it (``sign()`` has no
linearisation), the sampled, delayed loop is linearised about steady motion on the
scenario's reference (:mod:`wmr_opt.analysis`) and its spectral radius computed over a
latency grid at the worst corners of the uncertainty box. The border is the first latency
where the radius reaches 1. It is predicted for the estimators that hold each frame's
torque (no prediction); with prediction, the kernel runs the law every control period,
whose multi-rate analysis costs minutes per rate, so this stage leaves it to
``wmr-opt analyze``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from typing import Any

import numpy as np

from wmr_opt.analysis.border import loop_at, rank_vertices
from wmr_opt.analysis.check import loop_margins_radius
from wmr_opt.analysis.motion import LoopTiming
from wmr_opt.errors import ConfigError
from wmr_opt.sim.scenario import Scenario
from wmr_opt.study.loop_problem import problem_of

logger = logging.getLogger(__name__)

#: Corners checked on the latency grid: the worst of the ranking at zero latency.
CORNERS = 2


def _first_crossing(latency_s: np.ndarray, radius: np.ndarray) -> float:
    """The first latency [s] with radius >= 1, linear between grid points.

    NaN if there is none, 0 if the loop is already unstable at the first point.
    """
    above = np.nonzero(radius >= 1.0)[0]
    if above.size == 0:
        return math.nan
    k = int(above[0])
    if k == 0:
        return 0.0
    r0, r1 = radius[k - 1], radius[k]
    return float(latency_s[k - 1] + (1.0 - r0) / (r1 - r0) * (latency_s[k] - latency_s[k - 1]))


def predicted_border(scenario: Scenario, rates_hz: list[float], layers: list[list[float]],
                     latency_s: np.ndarray) -> list[dict[str, Any]]:
    """Spectral radius over (rate, latency) for each boundary layer, and its border.

    Parameters
    ----------
    scenario : Scenario
        The camera-loop scenario (its gains and reference; rate, latency and layer are
        replaced).
    rates_hz : list of float
        Camera rates [Hz].
    layers : list of [float, float]
        Boundary layers (Phi1 [m/s], Phi2 [rad/s]), each > 0.
    latency_s : numpy.ndarray
        Latency grid [s].

    Returns
    -------
    list of dict
        Per layer: ``boundary_layer``, ``rates_hz``, ``latency_s``, ``radius`` (rates x
        latencies; the largest over the corners checked), ``border_latency_s`` per rate
        (NaN: stable over the whole grid; 0: unstable at zero latency), ``corners``.
    """
    out = []
    for layer in layers:
        ctrl = dataclasses.replace(scenario.controller, boundary_layer=tuple(layer))
        try:
            base, _ = problem_of(dataclasses.replace(scenario, controller=ctrl))
        except ConfigError as err:
            logger.warning("no predicted border for layer %s: %s", layer, err)
            continue
        radius = np.zeros((len(rates_hz), len(latency_s)))
        corners_used = []
        for i, rate in enumerate(rates_hz):
            problem = dataclasses.replace(base, timing=LoopTiming(1.0 / rate, 0.0, False))
            ranked = [v.index for v in rank_vertices(problem)[:CORNERS]]
            corners_used.append(ranked)
            for j, lat in enumerate(latency_s):
                p = problem.with_latency(float(lat))
                try:
                    radius[i, j] = max(loop_margins_radius(loop_at(p, c)) for c in ranked)
                except ConfigError:
                    radius[i, j] = math.inf
        out.append({"boundary_layer": [float(x) for x in layer],
                    "rates_hz": [float(r) for r in rates_hz],
                    "latency_s": [float(x) for x in latency_s],
                    "radius": radius.tolist(),
                    "border_latency_s": [_first_crossing(latency_s, radius[i])
                                         for i in range(len(rates_hz))],
                    "corners": corners_used})
    return out
