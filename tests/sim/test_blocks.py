"""The C kernel runs samples in cache-sized blocks: results do not depend on the block."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from wmr_opt.control.estimator import EstimatorConfig
from wmr_opt.control.smc import CONTROLLER_PARAM_NAMES
from wmr_opt.errors import SimulationError
from wmr_opt.model.dynamics import MAX_STAGE_TURN_RAD
from wmr_opt.sim.batch import BatchInputs, simulate_batch
from wmr_opt.sim.measurement import MeasurementModel
from wmr_opt.sim.scenario import load_scenario

PAPER = Path(__file__).resolve().parents[2] / "studies" / "paper.toml"


def _paper(count: int, duration_s: float, rms_after_s: float,
           camera: MeasurementModel | None = None):
    """The paper's scenario, ``count`` samples over ``duration_s``; with ``camera``, seen by
    it through the EKF with prediction (and the boundary layer that loop needs)."""
    sc = load_scenario(PAPER)
    sc = dataclasses.replace(
        sc, samples=dataclasses.replace(sc.samples, count=count),
        simulation=dataclasses.replace(sc.simulation, duration_s=duration_s,
                                       rms_after_s=rms_after_s))
    if camera is not None:
        sc = dataclasses.replace(
            sc, controller=dataclasses.replace(sc.controller, boundary_layer=(0.02, 0.05)),
            measurement=camera, estimator=EstimatorConfig(kind="ekf", predict=True))
    return sc


def _runs(camera: bool):
    sc = _paper(100, 3.0, 1.0, MeasurementModel(
        camera_rate_hz=30.0, latency_s=0.04, position_noise_mm=1.0, heading_noise_deg=0.5,
        encoder_counts_per_rev=2000, frame_drop_probability=0.1) if camera else None)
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


@pytest.mark.parametrize("camera", [False, True])
def test_a_sample_blends_alone_whoever_shares_its_block(camera):
    """The law's second pass (the heading blend) runs where some sample of a block has
    |p| below its blend speed; a sample's result does not depend on its block-mates: the
    same in a batch of its own kind as among samples that blend at other times."""
    sc = _paper(32, 1.0, 0.5, MeasurementModel(
        camera_rate_hz=30.0, latency_s=0.04, position_noise_mm=1.0,
        encoder_counts_per_rev=2000) if camera else None)
    plants = sc.plants()
    cp = np.tile(sc.controller_parameters(), (32, 1))
    blend = CONTROLLER_PARAM_NAMES.index("heading_blend_speed_mps")
    slow = np.arange(32) % 3 == 0  # |p| (about 0.1 m/s) is below 0.5 m/s all the way
    cp[slow, blend] = 0.5
    seeds = 1000.0 + np.arange(32)

    def run(idx, block):
        inputs = BatchInputs(type(plants)(plants.params[idx], plants.disturbance_Nm[idx]),
                             cp[idx], sc.initial_state, noise_seed=seeds[idx])
        return simulate_batch(sc.reference, inputs, sc.settings(), threads=1, block=block)

    mixed = run(np.arange(32), 8)
    for idx in (np.flatnonzero(slow), np.flatnonzero(~slow)):
        alone = run(idx, 4096)
        assert np.array_equal(alone.final_state, mixed.final_state[idx])
        for name in mixed.metrics:
            assert np.array_equal(np.asarray(alone.metrics[name], float),
                                  np.asarray(mixed.metrics[name], float)[idx],
                                  equal_nan=True), name
    # and the blend acted: the same plants without it end elsewhere
    cp_off = cp.copy()
    cp_off[:, blend] = 0.02
    inputs = BatchInputs(plants, cp_off, sc.initial_state, noise_seed=seeds)
    off = simulate_batch(sc.reference, inputs, sc.settings(), threads=1, block=8)
    assert not np.array_equal(off.final_state[slow], mixed.final_state[slow])
    assert np.array_equal(off.final_state[~slow], mixed.final_state[~slow])


def test_a_sample_spinning_too_fast_for_the_small_turn_step_steps_alone():
    """The plant's second pass (the RK4 step with four sines and cosines) runs where some
    sample's stage turns more than MAX_STAGE_TURN_RAD; it does not touch the others."""
    sc = _paper(24, 0.2, 0.1)
    q0 = np.tile(np.asarray(sc.initial_state, dtype=float), (24, 1))
    spin = np.arange(24) % 5 == 2
    q0[spin, 4] = 2.5 * MAX_STAGE_TURN_RAD / sc.simulation.step_s  # rad/s: half-step 1.25x
    plants, cp = sc.plants(), np.tile(sc.controller_parameters(), (24, 1))

    def run(idx, block):
        inputs = BatchInputs(type(plants)(plants.params[idx], plants.disturbance_Nm[idx]),
                             cp[idx], q0[idx])
        return simulate_batch(sc.reference, inputs, sc.settings(), threads=1, block=block)

    mixed = run(np.arange(24), 8)
    for idx in (np.flatnonzero(spin), np.flatnonzero(~spin)):
        alone = run(idx, 4096)
        assert np.array_equal(alone.final_state, mixed.final_state[idx], equal_nan=True)
    calm = run(np.flatnonzero(~spin), 8)
    assert np.all(np.isfinite(calm.final_state))
