"""Evaluating study points: batch simulations over vertices, samples and offsets.

The evaluators here vectorise all points of a task into as few batch simulations as
possible and return one result per point; :mod:`wmr_opt.study.stages` maps each stage to
its evaluator. Nothing here touches the store: the driver alone writes results.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from wmr_opt.control.smc import SMCConfig
from wmr_opt.model.params import PlantBatch
from wmr_opt.sim.batch import BatchInputs, BatchResult, simulate_batch
from wmr_opt.sim.metrics import LOWER_BOUND_METRICS, METRIC_NAMES
from wmr_opt.sim.scenario import Scenario


def seed_of(point_id: str) -> int:
    """The random seed of a point: derived from its id, so it never depends on scheduling."""
    return int(point_id[:15], 16)


def controller_config(scenario: Scenario, gains: dict[str, Any] | None) -> SMCConfig:
    """The scenario's controller with ``gains`` (gamma, rho, eta, boundary_layer, ...) set."""
    changes = {k: tuple(v) if isinstance(v, list) else v for k, v in (gains or {}).items()}
    return dataclasses.replace(scenario.controller, **changes)


def controller_vector(scenario: Scenario, gains: dict[str, Any] | None) -> np.ndarray:
    """The per-sample controller parameter vector for ``gains``."""
    return scenario.controller_parameters(controller_config(scenario, gains))


def simulate(scenario: Scenario, plants: PlantBatch, cpar: np.ndarray,
             initial_state: np.ndarray | None = None,
             amplitude_Nm: np.ndarray | None = None,
             frequency_hz: float | None = None,
             noise_seed: np.ndarray | None = None) -> BatchResult:
    """One batch run with the scenario's settings (one thread: workers are processes).

    ``initial_state``, ``amplitude_Nm`` [N m] and ``frequency_hz`` [Hz] default to the
    scenario's; ``noise_seed`` (per sample, the camera loop's measurement noise) to the
    sample's index in the batch.
    """
    inputs = BatchInputs(
        plants, cpar, scenario.initial_state if initial_state is None else initial_state,
        np.array(scenario.disturbance.amplitude_Nm) if amplitude_Nm is None else amplitude_Nm,
        noise_seed)
    return simulate_batch(scenario.reference, inputs, scenario.settings(frequency_hz),
                          threads=1)


def sample_failures(metrics: dict[str, np.ndarray], criteria: dict[str, float]) -> np.ndarray:
    """Per sample: True where it diverged or violates any criterion."""
    fail = np.asarray(metrics["diverged"], dtype=bool).copy()
    for name, bound in criteria.items():
        values = np.asarray(metrics[name], dtype=float)
        with np.errstate(invalid="ignore"):
            if name in LOWER_BOUND_METRICS:
                bad = ~(values >= bound)
            else:
                bad = ~(values <= bound)
        fail |= bad
    return fail


def worst(name: str, values: np.ndarray) -> float:
    """The worst value of a metric over samples (the minimum for lower-bound metrics)."""
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return math.nan
    return float(np.nanmin(v) if name in LOWER_BOUND_METRICS else np.nanmax(v)) \
        if not np.all(np.isnan(v)) else math.nan


def summarize(metrics: dict[str, np.ndarray], criteria: dict[str, float]) -> dict[str, Any]:
    """Worst case and mean of each metric over the samples, and pass/fail."""
    fails = sample_failures(metrics, criteria)
    summary: dict[str, Any] = {"worst": {}, "mean": {}}
    for name in METRIC_NAMES:
        v = np.asarray(metrics[name], dtype=float)
        summary["worst"][name] = worst(name, v)
        with np.errstate(invalid="ignore"):
            summary["mean"][name] = float(np.mean(v)) if v.size else math.nan
    summary["failed_samples"] = int(fails.sum())
    summary["samples"] = int(fails.size)
    summary["passed"] = bool(fails.size > 0 and not fails.any())
    return summary


def metrics_lists(result: BatchResult, lo: int = 0, hi: int | None = None) -> dict[str, list]:
    """Per-sample metrics of samples ``lo:hi`` as JSON-ready lists."""
    out = {}
    for name in METRIC_NAMES:
        v = result.metrics[name][lo:hi]
        out[name] = [bool(x) for x in v] if v.dtype == bool else [float(x) for x in v]
    return out


def _as_arrays(metrics: dict[str, list]) -> dict[str, np.ndarray]:
    return {k: np.asarray(v) for k, v in metrics.items()}


def evaluate_on_vertices(scenario: Scenario, gains_list: list[dict[str, Any]],
                         criteria: dict[str, float], with_vertices: bool = False
                         ) -> list[dict[str, Any]]:
    """Each gain point against every vertex of the box, all in one batch.

    In the camera loop vertex ``j`` draws the measurement noise of seed ``j`` under every
    gain point (common random numbers): gain points are compared on the same frames, and
    a sweep's differences are the gains', not the noise's.

    ``with_vertices`` adds the vertices' parameters to each result (needed where a later
    stage starts from the worst vertex; left out of sweeps to keep results small).
    """
    vertices = scenario.uncertainty.vertices(scenario.nominal)
    nv = len(vertices)
    params = np.vstack([vertices.params] * len(gains_list))
    dist = np.vstack([vertices.disturbance_Nm] * len(gains_list))
    cpar = np.vstack([np.tile(controller_vector(scenario, g), (nv, 1)) for g in gains_list])
    res = simulate(scenario, PlantBatch(params, dist), cpar)
    out = []
    for j in range(len(gains_list)):
        m = metrics_lists(res, j * nv, (j + 1) * nv)
        res_j: dict[str, Any] = {"metrics": m, "summary": summarize(_as_arrays(m), criteria)}
        if with_vertices:
            res_j["vertices"] = {"params": vertices.params.tolist(),
                                 "disturbance_Nm": vertices.disturbance_Nm.tolist()}
        out.append(res_j)
    return out


def noise_seeds(point_id: str, n: int) -> np.ndarray:
    """Per-sample measurement-noise seeds of a point's ``n`` samples, from its id.

    Distinct points draw distinct noise (a Monte Carlo's chunks never repeat a stream);
    integers below 2^53, as the kernel takes them.
    """
    return float(seed_of(point_id) % 2**32) * 2.0**20 + np.arange(n, dtype=float)


def draw_samples(scenario: Scenario, n: int, seed: int, amplitude_max: list[float]
                 ) -> tuple[PlantBatch, np.ndarray]:
    """``n`` plants uniform in the box; sinusoid amplitudes uniform in [0, a_max].

    The constant part is drawn within ``d_max - a_max`` so that ``|d(t)| <= d_max``.
    """
    rng = np.random.default_rng(seed)
    plants = scenario.uncertainty.sample(n, rng, scenario.nominal)
    dmax = np.asarray(scenario.uncertainty.d_max_Nm)
    amax = np.minimum(np.asarray(amplitude_max, dtype=float), dmax)
    amp = rng.uniform(0.0, 1.0, size=(n, 2)) * amax
    room = dmax - amax
    const = rng.uniform(-1.0, 1.0, size=(n, 2)) * room
    return PlantBatch(plants.params, const), amp


def evaluate_montecarlo(scenario: Scenario, points: list[dict[str, Any]],
                        criteria: dict[str, float], kind_params: dict[str, Any]
                        ) -> list[dict[str, Any]]:
    """Monte Carlo chunks: each point draws its own samples from its seed."""
    plants_all, amps, sizes, gains_all, seeds = [], [], [], [], []
    for pt in points:
        seeds.append(noise_seeds(pt["id"], pt["params"]["size"]))
        pl, amp = draw_samples(scenario, pt["params"]["size"], seed_of(pt["id"]),
                               kind_params["sinusoid_amplitude_Nm"])
        plants_all.append(pl)
        amps.append(amp)
        sizes.append(len(pl))
        gains_all.append(np.tile(controller_vector(scenario, pt["params"].get("gains")),
                                 (len(pl), 1)))
    batch = PlantBatch(np.vstack([p.params for p in plants_all]),
                       np.vstack([p.disturbance_Nm for p in plants_all]))
    res = simulate(scenario, batch, np.vstack(gains_all), amplitude_Nm=np.vstack(amps),
                   frequency_hz=kind_params["sinusoid_frequency_hz"],
                   noise_seed=np.concatenate(seeds))
    out, lo = [], 0
    for pl, amp, size in zip(plants_all, amps, sizes, strict=True):
        m = metrics_lists(res, lo, lo + size)
        lo += size
        out.append({"metrics": m, "summary": summarize(_as_arrays(m), criteria),
                    "samples": {"params": pl.params.tolist(),
                                "disturbance_Nm": pl.disturbance_Nm.tolist(),
                                "amplitude_Nm": amp.tolist()}})
    return out


def evaluate_region(scenario: Scenario, points: list[dict[str, Any]],
                    criteria: dict[str, float]) -> list[dict[str, Any]]:
    """Initial offsets (all directions of a point in one batch) under a torque limit."""
    ref0 = scenario.reference.evaluate(np.array(0.0))
    x0, y0 = float(ref0.x[0]), float(ref0.y[0])
    states, cpars, sizes = [], [], []
    for pt in points:
        p = pt["params"]
        k = p["directions"]
        ang = 2 * math.pi * np.arange(k) / k
        q = np.tile(scenario.initial_state, (k, 1))
        q[:, 0] = x0 + p["offset_m"] * np.cos(ang)
        q[:, 1] = y0 + p["offset_m"] * np.sin(ang)
        states.append(q)
        cpars.append(np.tile(controller_vector(
            scenario, {"wheel_torque_limit_Nm": p["torque_limit_Nm"]}), (k, 1)))
        sizes.append(k)
    n = sum(sizes)
    plants = PlantBatch(np.tile(scenario.robot.as_vector(), (n, 1)),
                        np.tile(np.array(scenario.disturbance.constant_Nm), (n, 1)))
    res = simulate(scenario, plants, np.vstack(cpars), initial_state=np.vstack(states))
    out, lo = [], 0
    for size in sizes:
        m = metrics_lists(res, lo, lo + size)
        lo += size
        out.append({"metrics": m, "summary": summarize(_as_arrays(m), criteria)})
    return out
