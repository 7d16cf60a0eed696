"""The C kernel runs samples in cache-sized blocks: results do not depend on the block."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from wmr_opt.control.estimator import EstimatorConfig
from wmr_opt.errors import SimulationError
from wmr_opt.sim.batch import BatchInputs, simulate_batch
from wmr_opt.sim.measurement import MeasurementModel
from wmr_opt.sim.scenario import load_scenario

PAPER = Path(__file__).resolve().parents[2] / "studies" / "paper.toml"


def _runs(camera: bool):
    sc = load_scenario(PAPER)
    sc = dataclasses.replace(
        sc, samples=dataclasses.replace(sc.samples, count=100),
        simulation=dataclasses.replace(sc.simulation, duration_s=3.0, rms_after_s=1.0))
    if camera:
        sc = dataclasses.replace(
            sc, controller=dataclasses.replace(sc.controller, boundary_layer=(0.02, 0.05)),
            measurement=MeasurementModel(camera_rate_hz=30.0, latency_s=0.04,
                                         position_noise_mm=1.0, heading_noise_deg=0.5,
                                         encoder_counts_per_rev=2000,
                                         frame_drop_probability=0.1),
            estimator=EstimatorConfig(kind="ekf", predict=True))
    inputs = BatchInputs(sc.plants(), sc.controller_parameters(), sc.initial_state)
    seen = []
    out = {}
    for block, threads in ((8, 1), (16, 2), (24, 2), (64, 1), (4096, 2), (None, 2)):
        res = simulate_batch(sc.reference, inputs, sc.settings(), threads=threads,
                             block=block, progress=lambda d, t: seen.append((d, t)))
        out[(block, threads)] = res
    return out, seen


@pytest.mark.parametrize("camera", [False, True])
def test_results_do_not_depend_on_block_size_or_threads(camera):
    runs, seen = _runs(camera)
    ref = runs[(8, 1)]
    for key, res in runs.items():
        assert np.array_equal(res.final_state, ref.final_state), key
        for name in ref.metrics:
            assert np.array_equal(np.asarray(res.metrics[name], float),
                                  np.asarray(ref.metrics[name], float), equal_nan=True), \
                (key, name)
    # progress is reported per block and ends at the total
    assert seen and seen[-1][0] == seen[-1][1]
    assert len({d for d, _t in seen}) > 3


def test_a_block_must_be_whole_simd_vectors():
    sc = load_scenario(PAPER)
    inputs = BatchInputs(sc.plants(), sc.controller_parameters(), sc.initial_state)
    with pytest.raises(SimulationError, match="multiple of 8"):
        simulate_batch(sc.reference, inputs, sc.settings(), block=12)
