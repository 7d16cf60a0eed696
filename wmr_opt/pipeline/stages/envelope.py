"""The Monte Carlo stage's error over time: quantile envelopes of stored samples.

The study keeps per-sample metrics, not time histories. This step re-simulates the first
``samples`` of the study's stored samples (their plants, disturbances and sinusoid
amplitudes, exactly as drawn), the worst sample and the worst vertex, with the trace
recorded, and keeps the position error every ``decimate`` control periods.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from wmr_opt.model.params import PlantBatch
from wmr_opt.sim.batch import BatchInputs, simulate_batch
from wmr_opt.sim.scenario import Scenario
from wmr_opt.study.evaluate import controller_vector
from wmr_opt.study.montecarlo import concat_samples
from wmr_opt.study.store import StudyStore

logger = logging.getLogger(__name__)

#: Samples simulated per batch while recording (memory: K steps x channels x batch).
CHUNK = 32
#: Quantiles of the envelope.
QUANTILES = {"p50": 0.5, "p90": 0.9, "p99": 0.99, "max": 1.0}


def _errors(scenario: Scenario, params: np.ndarray, dist: np.ndarray, amp: np.ndarray,
            frequency_hz: float, decimate: int) -> tuple[np.ndarray, np.ndarray]:
    """Position error [m] over time of each sample (K', N) and the time [s] (K',)."""
    cp = controller_vector(scenario, None)
    out, t = [], None
    for lo in range(0, len(params), CHUNK):
        hi = min(lo + CHUNK, len(params))
        inputs = BatchInputs(PlantBatch(params[lo:hi], dist[lo:hi]),
                             np.tile(cp, (hi - lo, 1)), scenario.initial_state, amp[lo:hi],
                             np.arange(lo, hi, dtype=float))
        res = simulate_batch(scenario.reference, inputs, scenario.settings(frequency_hz),
                             record=True)
        tr = res.trace
        ch = tr.channels
        e = np.hypot(ch["x_m"] - tr.reference.x[0][:, None],
                     ch["y_m"] - tr.reference.y[0][:, None])
        out.append(e[::decimate])
        t = tr.t_s[::decimate]
    return np.hstack(out), np.asarray(t)


def error_envelope(scenario: Scenario, store: StudyStore, analysis: dict[str, Any],
                   kind_params: dict[str, Any], samples: int, decimate: int = 10
                   ) -> dict[str, Any]:
    """Quantiles over the first ``samples`` stored samples, and the worst runs' errors.

    Parameters
    ----------
    scenario : Scenario
        The study's scenario.
    store : StudyStore
        The Monte Carlo study's open store.
    analysis : dict
        Its analysis (``montecarlo.worst_sample``).
    kind_params : dict
        The study's ``[montecarlo]`` table (sinusoid frequency).
    samples : int
        Samples in the envelope.
    decimate : int
        Keep one control period in this many.

    Returns
    -------
    dict
        ``t_s``, ``quantiles`` (label -> error [m] over time), ``curves`` (the worst
        sample's and the worst vertex's error over time), ``samples``.
    """
    results = [r.result for r in store.points(stage="mc") if r.status == "done"]
    drawn = concat_samples(results)
    n = min(samples, len(drawn["params"]))
    freq = float(kind_params.get("sinusoid_frequency_hz", 0.0))
    err, t = _errors(scenario, drawn["params"][:n], drawn["disturbance_Nm"][:n],
                     drawn["amplitude_Nm"][:n], freq, decimate)
    quant = {k: np.quantile(err, q, axis=1) for k, q in QUANTILES.items()}
    curves: dict[str, np.ndarray] = {}
    worst = analysis["montecarlo"].get("worst_sample", {}).get("max_error_m")
    if worst is not None:
        e, _ = _errors(scenario, np.array([worst["params"]]),
                       np.array([worst["disturbance_Nm"]]), np.array([worst["amplitude_Nm"]]),
                       freq, decimate)
        curves["worst Monte Carlo sample (max error)"] = e[:, 0]
    vert = [r.result for r in store.points(stage="vertices") if r.status == "done"]
    if vert:
        vmax = np.asarray(vert[0]["metrics"]["max_error_m"], dtype=float)
        k = int(np.nanargmax(np.where(np.isfinite(vmax), vmax, -np.inf)))
        vertices = scenario.uncertainty.vertices(scenario.nominal)
        e, _ = _errors(scenario, vertices.params[k:k + 1], vertices.disturbance_Nm[k:k + 1],
                       np.zeros((1, 2)), 0.0, decimate)
        curves[f"worst vertex (#{k}, max error)"] = e[:, 0]
    return {"t_s": t, "quantiles": quant, "curves": curves, "samples": n}
