"""The law variant with the heading blend on in every sample (``blend_always``).

It leaves the unblended heading out of the law; a batch where every sample has the blend on
must give the same results, bit for bit, as the law that selects between both headings.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from wmr_opt.control.estimator import EstimatorConfig
from wmr_opt.control.smc import CONTROLLER_PARAM_NAMES, control_law
from wmr_opt.sim import batch
from wmr_opt.sim.batch import BatchInputs, kernel_variant, law_variant, simulate_batch
from wmr_opt.sim.measurement import MeasurementModel
from wmr_opt.sim.scenario import load_scenario

PAPER = Path(__file__).resolve().parents[2] / "studies" / "paper.toml"
BLEND = CONTROLLER_PARAM_NAMES.index("heading_blend_speed_mps")


def _scenario(camera: bool):
    sc = load_scenario(PAPER)
    sc = dataclasses.replace(
        sc, samples=dataclasses.replace(sc.samples, count=48),
        simulation=dataclasses.replace(sc.simulation, duration_s=2.0, rms_after_s=1.0),
        controller=dataclasses.replace(sc.controller, boundary_layer=(0.02, 0.05)))
    if camera:
        sc = dataclasses.replace(
            sc, measurement=MeasurementModel(camera_rate_hz=30.0, latency_s=0.04,
                                             position_noise_mm=1.0, heading_noise_deg=0.5,
                                             encoder_counts_per_rev=2000),
            estimator=EstimatorConfig(kind="ekf", predict=True))
    return sc


def test_the_variant_is_chosen_only_where_every_sample_blends():
    sc = _scenario(False)
    cp = np.tile(sc.controller_parameters(), (16, 1))
    table = np.zeros((3, 12))
    assert np.all(cp[:, BLEND] > 0)
    assert kernel_variant(cp, table) == (*law_variant(cp, table), True)
    one_off = cp.copy()
    one_off[5, BLEND] = 0.0
    assert kernel_variant(one_off, table) == (True, False, False)
    none = cp.copy()
    none[:, BLEND] = 0.0
    assert kernel_variant(none, table) == (False, False, False)


def test_the_law_computes_the_same_with_fewer_operations():
    both, always = control_law("nominal", True, False), control_law("nominal", True, False, True)
    def count(fn, op):
        return sum(fn.instruction_id(k) == op for k in range(fn.n_instructions()))

    assert always.n_instructions() < both.n_instructions() - 25
    assert count(always, ca.OP_ATAN2) == count(both, ca.OP_ATAN2) - 1
    assert count(always, ca.OP_DIV) < count(both, ca.OP_DIV) - 4
    assert always.name() != both.name()
    rng = np.random.default_rng(3)
    cp = np.ravel(_scenario(False).controller_parameters())
    for scale in (0.3, 0.03, 0.003, 0.0):  # |p| above, inside and below the blend
        q = [0.5, 0.3, 0.45, 0.2, 0.01] + scale * rng.standard_normal(5)
        q[3] = abs(q[3]) if scale else 0.0
        ref = [0.5, 0.2 * scale, 0.01, 0.0, 0.3, 0.1 * scale, -0.01, 0.0, 0.46, 0.02, 0.0, 0.0]
        a = both(q, ref, cp, np.ones(5), [0.1, 0.1])
        b = always(q, ref, cp, np.ones(5), [0.1, 0.1])
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(np.asarray(x), np.asarray(y)), scale


@pytest.mark.parametrize(("camera", "backend"), [(False, "c"), (False, "numpy"), (True, "c")])
def test_a_batch_runs_bit_identical_to_the_law_with_both_headings(camera, backend, monkeypatch):
    sc = _scenario(camera)
    inputs = BatchInputs(sc.plants(), sc.controller_parameters(), sc.initial_state)
    fast = simulate_batch(sc.reference, inputs, sc.settings(), threads=1, backend=backend)
    monkeypatch.setattr(batch, "kernel_variant",
                        lambda cp, table: (*law_variant(cp, table), False))
    slow = simulate_batch(sc.reference, inputs, sc.settings(), threads=1, backend=backend)
    assert fast.backend == slow.backend == backend
    assert np.array_equal(fast.final_state, slow.final_state)
    for name in slow.metrics:
        assert np.array_equal(np.asarray(fast.metrics[name], float),
                              np.asarray(slow.metrics[name], float), equal_nan=True), name
    assert np.ptp(fast.final_state[:, 0]) > 0  # the samples differ: a real batch
