"""The camera loop: frames, latency, noise, encoders and estimators in the C kernel."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from wmr_opt.control.estimator import EstimatorConfig
from wmr_opt.errors import ConfigError, SimulationError
from wmr_opt.model.params import PlantBatch
from wmr_opt.sim.batch import BatchInputs, simulate_batch
from wmr_opt.sim.camera import frame_schedule
from wmr_opt.sim.measurement import MeasurementModel
from wmr_opt.sim.scenario import load_scenario, scenario_from_dict

PAPER = Path(__file__).resolve().parents[2] / "studies" / "paper.toml"

#: A noisy camera like the paper's robot's: 30 Hz, 40 ms, 1 mm / 0.5 deg, 2000 counts/rev.
NOISY = MeasurementModel(camera_rate_hz=30.0, latency_s=0.04, position_noise_mm=1.0,
                         heading_noise_deg=0.5, encoder_counts_per_rev=2000)


def _scenario(duration_s: float = 20.0, count: int = 1, layer=(0.1, 0.3), **changes):
    sc = load_scenario(PAPER)
    sim = dataclasses.replace(sc.simulation, duration_s=duration_s,
                              rms_after_s=min(sc.simulation.rms_after_s, duration_s / 2))
    return dataclasses.replace(
        sc, controller=dataclasses.replace(sc.controller, boundary_layer=layer),
        simulation=sim, samples=dataclasses.replace(sc.samples, count=count), **changes)


def _same(a, b) -> bool:
    return all(np.array_equal(np.asarray(a.metrics[k], float), np.asarray(b.metrics[k], float),
                              equal_nan=True) for k in a.metrics) and \
        np.array_equal(a.final_state, b.final_state)


@pytest.mark.parametrize("period_s, layer", [(0.001, (0.0, 0.0)), (0.01, (0.05, 0.1))])
def test_a_perfect_camera_at_the_control_rate_is_the_ideal_loop_bit_for_bit(period_s, layer):
    sc = _scenario(duration_s=6.0, count=16, layer=layer)
    sc = dataclasses.replace(sc, controller=dataclasses.replace(
        sc.controller, control_period_s=period_s))
    ideal = sc.run(record=False)
    camera = dataclasses.replace(sc, measurement=MeasurementModel(
        camera_rate_hz=1.0 / period_s)).run(record=False)
    assert _same(ideal, camera)
    assert np.all(camera.metrics["estimate_position_rms_m"] == 0.0)
    assert np.all(camera.metrics["frames_dropped"] == 0)


def test_latency_without_prediction_loses_the_robot_and_prediction_recovers_it():
    """The issue's case: paper gains, boundary layer (0.1, 0.3), 25 Hz, 40 ms."""
    sc = _scenario()
    sc = dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation,
                                                                error_bound_m=0.5))
    meas = MeasurementModel(camera_rate_hz=25.0, latency_s=0.04)
    late = dataclasses.replace(sc, measurement=meas).run(record=False).metrics
    assert late["diverged"][0]
    predicted = dataclasses.replace(sc, measurement=meas,
                                    estimator=EstimatorConfig(predict=True))
    m = predicted.run(record=False).metrics
    assert not m["diverged"][0]
    assert m["max_error_m"][0] < 0.01


def test_the_ekf_beats_the_raw_camera_and_the_differentiating_baseline():
    runs = {}
    for est in (EstimatorConfig(kind="differentiate", predict=True),
                EstimatorConfig(kind="ekf", predict=True)):
        sc = _scenario(count=8, measurement=NOISY, estimator=est)
        runs[est.kind] = sc.run(record=False).metrics
    ekf, diff = runs["ekf"], runs["differentiate"]
    # the camera's own position error per frame is sqrt(2) * 1 mm
    assert np.all(ekf["estimate_position_rms_m"] < np.sqrt(2) * 1e-3)
    assert np.all(ekf["estimate_speed_rms_mps"] < diff["estimate_speed_rms_mps"])
    assert not np.any(ekf["diverged"]) and np.all(ekf["max_error_m"] < 0.01)


def test_the_estimate_is_traced_and_lags_without_prediction():
    sc = _scenario(duration_s=4.0, measurement=NOISY,
                   estimator=EstimatorConfig(kind="ekf", predict=False))
    tr = sc.run(record=True).trace.channels
    assert "xhat_m" in tr and tr["xhat_m"].shape == tr["x_m"].shape
    first = int(round(0.04 / 0.001))  # the first frame arrives after the latency
    assert np.all(tr["tau1_Nm"][:first] == 0.0) and tr["tau1_Nm"][first, 0] != 0.0
    est_err = np.hypot(tr["xhat_m"] - tr["x_m"], tr["yhat_m"] - tr["y_m"])[first:]
    assert 0 < np.median(est_err) < 0.02


def test_noise_is_reproducible_and_does_not_depend_on_the_batch():
    sc = _scenario(duration_s=3.0, count=12, measurement=NOISY,
                   estimator=EstimatorConfig(kind="ekf", predict=True))
    a, b = sc.run(record=False), sc.run(record=False)
    assert _same(a, b)
    settings = sc.settings()
    plants = sc.plants()
    cpar, q0 = sc.controller_parameters(), sc.initial_state
    fifth = PlantBatch(plants.params[5:6], plants.disturbance_Nm[5:6])
    one = simulate_batch(sc.reference, BatchInputs(fifth, cpar, q0, noise_seed=np.array([5.0])),
                         settings)
    assert one.metrics["rms_error_m"][0] == a.metrics["rms_error_m"][5]
    other = dataclasses.replace(sc, measurement=dataclasses.replace(NOISY, seed=1))
    assert other.run(record=False).metrics["rms_error_m"][5] != a.metrics["rms_error_m"][5]


def test_lost_frames_are_counted_and_a_latency_is_rounded_to_the_control_period():
    lossy = dataclasses.replace(NOISY, frame_drop_probability=0.2)
    sc = _scenario(duration_s=10.0, count=32, measurement=lossy,
                   estimator=EstimatorConfig(kind="ekf", predict=True))
    m = sc.run(record=False).metrics
    frames = 300
    assert 0.15 * frames < np.mean(m["frames_dropped"]) < 0.25 * frames
    assert not np.any(m["diverged"])
    near = dataclasses.replace(sc, measurement=dataclasses.replace(lossy, latency_s=0.0402))
    assert _same(sc.run(record=False), near.run(record=False))


def test_frame_schedule_rounds_to_ticks_and_sizes_its_rings():
    s = frame_schedule(1000, 0.001, 30.0, 0.0404)
    exposed = np.flatnonzero(s.table[:, 0] >= 0)
    assert list(exposed[:4]) == [0, 33, 67, 100] and s.latency_ticks == 40
    arrived = np.flatnonzero(s.table[:, 1] >= 0)
    assert list(arrived[:2]) == [40, 73] and list(s.table[arrived[:2], 2]) == [0, 33]
    assert s.frame_slots >= 3 and s.tick_slots >= 34 + 40
    with pytest.raises(SimulationError, match="camera_rate_hz"):
        frame_schedule(100, 0.01, 200.0, 0.0)


def test_bad_measurement_and_estimator_tables_are_named():
    with pytest.raises(ConfigError, match="measurement.camera_rate_hz"):
        scenario_from_dict({"measurement": {"camera_rate_hz": 2000.0}})
    with pytest.raises(ConfigError, match="measurement.position_noise_mm"):
        scenario_from_dict({"measurement": {"position_noise_mm": "lots"}})
    with pytest.raises(ConfigError, match="measurement.calibration"):
        scenario_from_dict({"measurement": {"position_noise_mm": "calibration"}})
    with pytest.raises(ConfigError, match="estimator.kind"):
        scenario_from_dict({"estimator": {"kind": "kalman"}})
    with pytest.raises(ConfigError, match="measurement.frame_drop_probability"):
        scenario_from_dict({"measurement": {"frame_drop_probability": 1.0}})


def test_the_numpy_backend_runs_the_camera_loop_reference():
    """``backend="numpy"`` runs the NumPy reference (tests/sim/test_camera_reference.py
    compares it with the kernel); the metrics say how many frames were lost."""
    sc = _scenario(duration_s=0.5, measurement=dataclasses.replace(
        NOISY, frame_drop_probability=0.5))
    result = sc.run(record=False, backend="numpy")
    assert result.backend == "numpy"
    assert 0 < result.metrics["frames_dropped"][0] < 15  # 15 frames in 0.5 s at 30 Hz


def test_a_noise_map_beyond_the_cameras_view_is_said(caplog):
    cal = PAPER.parent / "cameras" / "paper_calibration.toml"
    sc = scenario_from_dict({"measurement": {"camera_rate_hz": 30.0,
                                             "position_noise_mm": "calibration",
                                             "calibration": str(cal)}})
    with caplog.at_level("WARNING"):
        loop = sc.camera_loop()
    assert 0.0 < loop.grid.in_view < 0.2  # the paper camera sees 0.26 m x 0.21 m of 1.9 m
    assert "images only" in caplog.text and loop.description()["noise_map_in_view"] < 0.2


#: The EKF with prediction of the fixed-lag replay it replaced (commit 7781ca5), on the
#: loop below: mean over its 64 samples of the estimate's position RMS [mm], heading RMS
#: [mrad] and speed RMS [mm/s], by (frame drop probability, latency [s]).
_REPLAY_ESTIMATE = {(0.0, 0.06): (0.6351, 3.6282, 13.830), (0.0, 0.1): (0.6715, 3.7088, 13.879),
                    (0.2, 0.06): (0.6918, 3.8461, 13.859), (0.2, 0.1): (0.7300, 3.9289, 13.851)}


@pytest.mark.parametrize("drop, latency_s", sorted(_REPLAY_ESTIMATE))
def test_the_clones_estimate_within_one_percent_of_the_replay(drop, latency_s):
    """The certification's loop (30 Hz, 1.45 mm, 1 deg, 2000 counts, boundary layer): two
    frames in flight at 60 ms, three at 100 ms; lost frames drop their clones."""
    sc = _scenario(duration_s=10.0, count=64, layer=(0.02, 0.05))
    sc = dataclasses.replace(
        sc, simulation=dataclasses.replace(sc.simulation, rms_after_s=2.0),
        controller=dataclasses.replace(sc.controller, wheel_torque_limit_Nm=20.0),
        measurement=MeasurementModel(camera_rate_hz=30.0, latency_s=latency_s,
                                     position_noise_mm=1.45, heading_noise_deg=1.0,
                                     encoder_counts_per_rev=2000,
                                     frame_drop_probability=drop),
        estimator=EstimatorConfig(kind="ekf", predict=True))
    m = sc.run(record=False).metrics
    got = (1e3 * np.mean(m["estimate_position_rms_m"]),
           1e3 * np.mean(m["estimate_heading_rms_rad"]),
           1e3 * np.mean(m["estimate_speed_rms_mps"]))
    for value, replay in zip(got, _REPLAY_ESTIMATE[(drop, latency_s)], strict=True):
        assert value <= 1.01 * replay
    assert not np.any(m["diverged"]) and np.all(m["max_error_m"] < 0.005)


#: Worst maximum tracking error [m] over the 64 samples of the paper's loop (boundary layer
#: (0.1, 0.3)) seen by a 25 Hz camera without noise and without encoders, EKF, by (predict,
#: latency [s], duration [s]), as the code before the clones gave it (main at a5ac9f1: the
#: fixed-lag replay, the Euler covariance step). 44 ms keeps two frames in flight.
_BEFORE_CLONES = {(True, 0.04, 20.0): 0.007115, (True, 0.044, 20.0): 0.007390,
                  (False, 0.04, 3.0): 0.012806, (False, 0.044, 3.0): 0.034134}
#: How much worse than before a case may be: the clones fuse about another linearisation.
_MARGIN = {True: 1.02, False: 1.001}


@pytest.mark.parametrize("predict, latency_s, duration_s", sorted(_BEFORE_CLONES))
def test_a_noiseless_camera_without_encoders_tracks_as_before_the_clones(predict, latency_s,
                                                                         duration_s):
    """The clones' nearly singular case (the filter's position noise floored) and the EKF
    without prediction (its covariance step and arithmetic kept from before the clones;
    the loop is fragile there, a late frame being fused as current)."""
    sc = _scenario(duration_s=duration_s, count=64,
                   measurement=MeasurementModel(camera_rate_hz=25.0, latency_s=latency_s,
                                                position_noise_mm=0.0,
                                                encoder_counts_per_rev=0),
                   estimator=EstimatorConfig(kind="ekf", predict=predict))
    worst = float(np.max(sc.run(record=False).metrics["max_error_m"]))
    assert worst <= _MARGIN[predict] * _BEFORE_CLONES[(predict, latency_s, duration_s)]
