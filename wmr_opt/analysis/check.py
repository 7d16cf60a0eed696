"""The linear prediction checked against a simulation, point by point.

Each point (latency, boundary-layer scale) is linearised (predicted stable or not) and
simulated from its steady state with a small perturbation of the lateral error, small
enough that the law stays inside its boundary layers (the region the linearisation
describes). The simulated verdict (:func:`simulated_verdict`): the motion from frame to
frame has died down by the end (stable); else diverged or far from the steady offset
(unstable); else undecided. The simulator is
:func:`~wmr_opt.analysis.loopsim.simulate_sampled_loop` unless another with its signature
is passed in (e.g. from the command layer).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from wmr_opt.analysis.loopsim import (
    LoopSimInputs,
    LoopSimResult,
    simulate_sampled_loop,
    state_from_path_frame,
)
from wmr_opt.analysis.problem import LoopProblem
from wmr_opt.trajectory import CircleTrajectory, LineTrajectory, Trajectory

#: The simulated verdict: frame-to-frame motion below this fraction of the start's is "stable".
DECAYED = 0.5
#: The simulated verdict: a deviation above this multiple of the perturbation is "unstable".
GROWN = 5.0

Simulator = Callable[..., LoopSimResult]


def canonical_reference(problem: LoopProblem, duration_s: float) -> Trajectory:
    """The reference of the problem's motion, starting at the origin heading along +x."""
    m = problem.motion
    if m.curvature_1pm == 0:
        return LineTrajectory((0.0, 0.0), 0.0, m.speed_mps, duration_s)
    radius = 1.0 / abs(m.curvature_1pm)
    clockwise = m.curvature_1pm < 0
    center = (0.0, -radius if clockwise else radius)
    start = np.pi / 2 if clockwise else -np.pi / 2
    return CircleTrajectory(center, radius, m.speed_mps, start, duration_s, clockwise)


def simulated_verdict(result: LoopSimResult, steady_path_error_m: np.ndarray,
                      start_deviation_m: float) -> list[str]:
    """``"stable"``, ``"unstable"`` or ``"undecided"`` per sample (see the module docstring).

    Stable: the change of ``(e_t, e_n)`` from frame to frame over the last quarter of the
    run is below half of what it was over the first quarter: the loop settles, on the
    predicted steady offset or (where the estimate drifts between frames, as the kernel's
    prediction does without a disturbance model) on a frame-periodic orbit near it; a
    start-up transient of the simulator does not count against it. Otherwise unstable:
    diverged, or more than five times the initial perturbation from the predicted steady
    offset at the end.

    Parameters
    ----------
    result : LoopSimResult
        The simulation.
    steady_path_error_m : numpy.ndarray
        (N, 2) the predicted steady ``(e_t, e_n)`` [m].
    start_deviation_m : float
        The size of the initial perturbation [m].
    """
    dev = result.deviation_m(steady_path_error_m)
    steps = np.linalg.norm(np.diff(result.path_error_m, axis=0), axis=2)
    steps = np.where(np.isfinite(steps), steps, np.inf)
    quarter = max(1, steps.shape[0] // 4)
    head = np.maximum(np.max(steps[:quarter], axis=0), 1e-15)
    tail_steps = np.max(steps[-quarter:], axis=0)
    tail_dev = np.max(dev[-quarter:], axis=0)
    out = []
    for i in range(dev.shape[1]):
        if tail_steps[i] < DECAYED * head[i] and not result.diverged[i]:
            out.append("stable")
        elif result.diverged[i] or tail_dev[i] > GROWN * start_deviation_m:
            out.append("unstable")
        else:
            out.append("undecided")
    return out


def check_points(problem: LoopProblem, plant: np.ndarray, disturbance_Nm: np.ndarray,
                 points: Sequence[tuple[float, float]], *, duration_s: float = 8.0,
                 perturbation_m: float = 1e-4, simulator: Simulator | None = None
                 ) -> list[dict[str, Any]]:
    """Predicted and simulated stability at each (latency [s], layer scale) point.

    Parameters
    ----------
    problem : LoopProblem
        The loop (its latency and layers are replaced by each point's).
    plant : numpy.ndarray
        (5,) the plant simulated and linearised (SI).
    disturbance_Nm : numpy.ndarray
        (2,) its constant disturbance [N m].
    points : sequence of (float, float)
        ``(latency_s, layer_scale)`` pairs.
    duration_s : float
        Simulated time per point [s].
    perturbation_m : float
        Initial lateral offset from the steady state [m].
    simulator : callable, optional
        Replaces :func:`simulate_sampled_loop` (same signature and result).

    Returns
    -------
    list of dict
        Per point: ``latency_s``, ``layer_scale``, ``spectral_radius``,
        ``predicted_stable``, ``simulated`` (the verdict) and ``max_deviation_m``.
    """
    sim = simulator or simulate_sampled_loop
    reference = canonical_reference(problem, duration_s + 10.0)
    plant, dist = np.asarray(plant, float), np.asarray(disturbance_Nm, float)
    out = []
    by_latency: dict[float, list[float]] = {}
    for latency, scale in points:
        by_latency.setdefault(float(latency), []).append(float(scale))
    for latency, scales in by_latency.items():
        problems = [problem.with_latency(latency).with_layer_scale(s) for s in scales]
        loops = [p.linearize(plant, dist) for p in problems]
        xi0 = np.array([lp.steady_state + np.array([0.0, perturbation_m, 0.0, 0.0, 0.0])
                        for lp in loops])
        n = len(scales)
        inputs = LoopSimInputs(np.tile(plant, (n, 1)), np.tile(dist, (n, 1)),
                               np.array([p.cpar for p in problems]),
                               state_from_path_frame(xi0, reference, 0.0),
                               np.tile(-dist, (n, 1)), problem.nominal.as_vector())
        result = sim(reference, inputs, problems[0].timing, duration_s,
                     accel_estimate=problem.controller.accel_estimate)
        steady = np.array([lp.steady_state[:2] for lp in loops])
        verdicts = simulated_verdict(result, steady, perturbation_m)
        dev = np.max(result.deviation_m(steady), axis=0)
        for s, lp, v, dv in zip(scales, loops, verdicts, dev, strict=True):
            margins = loop_margins_radius(lp)
            out.append({"latency_s": latency, "layer_scale": s, "spectral_radius": margins,
                        "predicted_stable": margins < 1.0, "simulated": v,
                        "max_deviation_m": float(dv)})
    return out


def loop_margins_radius(loop: Any) -> float:
    """The spectral radius of a linearised loop (its largest closed-loop pole modulus)."""
    from wmr_opt.analysis.discrete import delayed_plant, law_gain

    if loop.timing.multirate:
        from wmr_opt.analysis.multirate import radius

        return radius(loop, loop.B_nominal, loop.timing.law_period_s)

    plant = delayed_plant(loop.A, loop.B, loop.timing)
    closed = np.asarray(plant.A) + np.asarray(plant.B) @ law_gain(loop)
    return float(np.max(np.abs(np.linalg.eigvals(closed))))


