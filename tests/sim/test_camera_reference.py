"""The NumPy reference of the camera loop against the C kernel, on random scenarios.

The kernel compiles the formulas with ``-ffast-math`` (contractions, reassociation, vector
sines); the reference evaluates the same CasADi functions in IEEE order. The two then agree
to rounding amplified by the loop: on the boundary-layer law over 0.8 s, positions within
1e-10 m (measured: at most 1.3e-14 m) and metrics within 1e-8 relative (measured: at
most 3e-11). The ideal and differentiating estimators without prediction are
delay-unstable beyond a tick of latency (docs/camera_loop.md §5), and an unstable loop
amplifies rounding without bound; they are drawn with a latency of at most one tick.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from wmr_opt.control.estimator import ESTIMATOR_KINDS, EstimatorConfig
from wmr_opt.sim.measurement import MeasurementModel
from wmr_opt.sim.scenario import load_scenario, scenario_from_dict

PAPER = Path(__file__).resolve().parents[2] / "studies" / "paper.toml"
POSITION_TOL_M = 1e-10
METRIC_RTOL = 1e-8


def _random_scenario(rng: np.random.Generator, kind: str, predict: bool):
    unstable = kind != "ekf" and not predict
    latency_ticks = int(rng.choice([0, 1] if unstable else [0, 1, 25, 40, 70]))
    noisy = bool(rng.integers(2))
    meas = MeasurementModel(
        camera_rate_hz=float(rng.choice([20.0, 30.0, 50.0, 100.0])),
        latency_s=latency_ticks * 1e-3, position_noise_mm=1.0 if noisy else 0.0,
        heading_noise_deg=0.5 if noisy else 0.0,
        encoder_counts_per_rev=int(rng.choice([0, 2000])),
        frame_drop_probability=float(rng.choice([0.0, 0.2])), seed=int(rng.integers(1000)))
    sc = load_scenario(PAPER)
    return dataclasses.replace(
        sc, controller=dataclasses.replace(sc.controller, boundary_layer=(0.1, 0.3)),
        simulation=dataclasses.replace(sc.simulation, duration_s=0.8, rms_after_s=0.4),
        samples=dataclasses.replace(sc.samples, count=4),
        measurement=meas, estimator=EstimatorConfig(kind=kind, predict=predict))


CASES = [(kind, predict, seed) for kind in ESTIMATOR_KINDS for predict in (False, True)
         for seed in (1, 2)]


@pytest.mark.parametrize("kind, predict, seed", CASES)
def test_the_numpy_reference_follows_the_c_kernel(kind, predict, seed):
    sc = _random_scenario(np.random.default_rng([seed, len(kind), int(predict)]), kind,
                          predict)
    c = sc.run(record=True, backend="c")
    ref = sc.run(record=True, backend="numpy")
    assert (c.backend, ref.backend) == ("c", "numpy")
    for name in ("x_m", "y_m", "xhat_m", "yhat_m"):
        a, b = c.trace.channels[name], ref.trace.channels[name]
        assert np.array_equal(np.isnan(a), np.isnan(b)), name  # the same ticks without estimate
        assert np.nanmax(np.abs(a - b)) <= POSITION_TOL_M, name
    assert np.max(np.abs(c.final_state[:, :2] - ref.final_state[:, :2])) <= POSITION_TOL_M
    for name, value in c.metrics.items():
        a, b = np.asarray(value, float), np.asarray(ref.metrics[name], float)
        assert np.array_equal(np.isfinite(a), np.isfinite(b)), name
        fin = np.isfinite(a)
        assert np.allclose(a[fin], b[fin], rtol=METRIC_RTOL, atol=1e-12), name
    # the same noise stream: the same frames lost, sample by sample
    assert np.array_equal(c.metrics["frames_dropped"], ref.metrics["frames_dropped"])


def test_the_reference_loses_frames_and_delays_the_estimate_as_the_kernel_does():
    """Every part on: 30 Hz, 100 ms (four frames in flight), 30 % lost frames, noise,
    encoders, the EKF with its clones and its replayed start; no estimate before the
    first frame has arrived, then the kernel's, to rounding."""
    sc = _random_scenario(np.random.default_rng(0), "ekf", True)
    sc = dataclasses.replace(sc, measurement=MeasurementModel(
        camera_rate_hz=30.0, latency_s=0.1, position_noise_mm=1.0, heading_noise_deg=0.5,
        encoder_counts_per_rev=2000, frame_drop_probability=0.3, seed=5))
    c = sc.run(record=True, backend="c")
    ref = sc.run(record=True, backend="numpy")
    xhat = ref.trace.channels["xhat_m"]
    assert np.all(np.isnan(xhat[:100]))  # no frame has arrived before 100 ms
    assert np.array_equal(np.isnan(xhat), np.isnan(c.trace.channels["xhat_m"]))
    assert np.all(ref.metrics["frames_dropped"] > 0)
    assert np.array_equal(c.metrics["frames_dropped"], ref.metrics["frames_dropped"])
    for name in ("x_m", "y_m", "xhat_m", "yhat_m", "phihat_rad"):
        assert np.nanmax(np.abs(c.trace.channels[name] - ref.trace.channels[name])) \
            <= POSITION_TOL_M, name
    assert np.all(ref.metrics["estimate_position_rms_m"] < 2e-3)


def test_the_reference_draws_the_noise_of_a_calibration_map_as_the_kernel_does():
    """A noise map over the floor (25 x 25 nodes, bilinear, clamped): the measured poses, so
    the EKF's estimate and its errors, as the kernel's."""
    cal = PAPER.parent / "cameras" / "paper_calibration.toml"
    sc = scenario_from_dict({
        "controller": {"boundary_layer": [0.1, 0.3]},
        "reference": {"kind": "circle", "center_m": [0.0, 0.05], "radius_m": 0.05,
                      "speed_mps": 0.02},
        "initial": {"position_m": [0.0, 0.0], "heading_deg": 0.0},
        "simulation": {"duration_s": 0.6, "rms_after_s": 0.3},
        "samples": {"count": 3},
        "measurement": {"camera_rate_hz": 30.0, "latency_s": 0.04,
                        "position_noise_mm": "calibration", "calibration": str(cal),
                        "pixel_noise_px": 0.5, "heading_noise_deg": 0.5, "seed": 3},
        "estimator": {"kind": "differentiate", "predict": True}})
    assert sc.camera_loop().grid.factors_m.shape[:2] == (25, 25)
    c = sc.run(record=True, backend="c")
    ref = sc.run(record=True, backend="numpy")
    # the differentiated speeds carry the position noise divided by the frame gap
    for name in ("xhat_m", "yhat_m", "vhat_mps"):
        a, b = c.trace.channels[name], ref.trace.channels[name]
        assert np.nanmax(np.abs(a - b)) <= POSITION_TOL_M, name
    assert np.allclose(c.metrics["estimate_position_rms_m"],
                       ref.metrics["estimate_position_rms_m"], rtol=METRIC_RTOL)
    assert np.all(ref.metrics["estimate_position_rms_m"] > 1e-4)  # the map's noise is there
