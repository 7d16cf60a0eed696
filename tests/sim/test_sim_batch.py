import math

import numpy as np
import pytest

from wmr_opt.control.smc import CONTROLLER_PARAM_NAMES, SMCConfig
from wmr_opt.errors import SimulationError
from wmr_opt.model.params import PlantBatch, RobotParams, UncertaintyBox
from wmr_opt.sim import kernel
from wmr_opt.sim.batch import BatchInputs, RunSettings, simulate_batch
from wmr_opt.sim.metrics import METRIC_NAMES
from wmr_opt.trajectory import CircleTrajectory

RP, BOX = RobotParams(), UncertaintyBox()
Q0 = np.array([0.28, 0.395, math.radians(5.0), 0.0, 0.0])
CIRCLE = CircleTrajectory((0.3, 0.9), 0.5, 0.1, -math.pi / 2, 20.0)
NEEDS_CC = pytest.mark.skipif(kernel.find_compiler() is None,
                              reason="no C compiler on this machine: only the NumPy path runs")


def _run(trajectory, plants, cps, q0, *, disturbance_amplitude_Nm=None, record=False,
         backend="auto", threads=None, progress=None, **settings):
    """simulate_batch with the per-sample inputs and settings spelled out."""
    inputs = BatchInputs(plants, cps, q0, disturbance_amplitude_Nm)
    return simulate_batch(trajectory, inputs, RunSettings(**settings), record=record,
                          backend=backend, threads=threads, progress=progress)


def _cp(**kw):
    return SMCConfig(**kw).parameter_vector(RP, BOX)


def test_paper_scenario_matches_equations_md():
    """docs/equations.md §3: 27 um RMS floor with sign(); peak torque ~9.5 N m."""
    r = _run(CIRCLE, PlantBatch.single(RP, (0.3, 0.3)), _cp(), Q0)
    m = r.metrics
    assert 20e-6 < m["rms_error_m"][0] < 35e-6
    assert 9.0 < m["peak_wheel_torque_Nm"][0] < 10.0
    assert m["t_settle_1mm_s"][0] < 3.0 and not m["diverged"][0]
    assert m["s1_switches_per_s"][0] > 100  # sign() chatters at the sampling rate


def test_boundary_layer_stops_switching_and_bounds_rms():
    """docs/equations.md §3: Phi = (5 mm/s, 10 mrad/s) -> 0.08 mm at d = 0.3, <= 0.13 mm."""
    cp = _cp(boundary_layer=(0.005, 0.01))
    r = _run(CIRCLE, PlantBatch.single(RP, (0.3, 0.3)), cp, Q0)
    assert r.metrics["rms_error_m"][0] == pytest.approx(0.08e-3, rel=0.05)
    assert r.metrics["s1_switches_per_s"][0] < 1.0
    v = _run(CIRCLE, BOX.vertices(RP), cp, Q0)
    assert v.metrics["rms_error_m"].max() < 0.14e-3


def test_large_offset_needs_torque_and_diverges_with_a_limit():
    """docs/equations.md §3: 184 N m for a 0.49 m offset; +-20 N m diverges."""
    traj = CircleTrajectory((0.0, 0.5), 0.5, 0.1, -math.pi / 2, 20.0)
    cps = np.stack([_cp(), _cp(wheel_torque_limit_Nm=20.0)])
    plants = PlantBatch.single(RP, (0.3, 0.3)).concat(PlantBatch.single(RP, (0.3, 0.3)))
    m = _run(traj, plants, cps, Q0).metrics
    assert m["peak_wheel_torque_Nm"][0] == pytest.approx(184, rel=0.03)
    assert not m["diverged"][0]
    assert m["diverged"][1] and m["peak_wheel_torque_Nm"][1] <= 20.0 + 1e-9
    assert m["saturation_fraction"][1] > 0


def test_acceleration_estimates_settle_alike():
    times = []
    for acc in ("nominal", "equivalent", "true"):
        r = _run(CIRCLE, PlantBatch.single(RP, (0.3, 0.3)), _cp(accel_estimate=acc),
                           Q0, accel_estimate=acc)
        times.append(r.metrics["t_settle_1mm_s"][0])
    assert max(times) - min(times) <= 1e-3 + 1e-12


def test_batch_equals_individual_runs():
    plants = BOX.sample(5, np.random.default_rng(7), RP)
    q0 = np.tile(Q0, (5, 1))
    q0[:, 0] += np.linspace(-0.05, 0.05, 5)
    cps = np.stack([_cp(gamma=g, boundary_layer=(0.005, 0.01)) for g in (3, 4, 5, 6, 7)])
    together = _run(CIRCLE, plants, cps, q0, duration_s=6.0)
    for i in range(5):
        alone = _run(CIRCLE, PlantBatch(plants.params[i:i + 1],
                                                  plants.disturbance_Nm[i:i + 1]),
                               cps[i], q0[i], duration_s=6.0)
        for name, values in together.metrics.items():
            assert alone.metrics[name][0] == pytest.approx(values[i], rel=1e-9, abs=1e-12), name


@NEEDS_CC
def test_c_and_numpy_paths_agree():
    plants = BOX.sample(3, np.random.default_rng(1), RP)
    cps = np.stack([_cp(boundary_layer=(0.005, 0.01)), _cp(), _cp(wheel_torque_limit_Nm=8.0)])
    kw = dict(duration_s=3.0, rms_after_s=1.0, record=True, disturbance_amplitude_Nm=[0.2, 0.1],
              disturbance_frequency_hz=0.5)
    c = _run(CIRCLE, plants, cps, Q0, backend="c", **kw)
    p = _run(CIRCLE, plants, cps, Q0, backend="numpy", **kw)
    assert c.backend == "c" and p.backend == "numpy"
    # smooth (boundary layer) sample: trajectories agree to rounding
    for name in ("x_m", "y_m", "phi_rad", "v_mps", "w_radps"):
        assert np.max(np.abs(c.trace.channels[name][:, 0] - p.trace.channels[name][:, 0])) < 1e-9
    # every metric of every sample: the same formulas, so rounding-level differences on
    # continuous metrics; event metrics (times, counts per second) at most one event apart
    events = {"t_settle_1mm_s": 1e-3, "t_settle_1cm_s": 1e-3, "saturation_fraction": 1 / 3000,
              "s1_switches_per_s": 1 / 3.0, "s2_switches_per_s": 1 / 3.0}
    assert set(c.metrics) == set(METRIC_NAMES) == set(p.metrics)
    for name in METRIC_NAMES:
        np.testing.assert_allclose(c.metrics[name], p.metrics[name], rtol=1e-9,
                                   atol=events.get(name, 0.0) + 1e-15, err_msg=name)
    assert not np.any(c.metrics["diverged"])


def test_divergence_is_flagged_and_the_batch_goes_on():
    plants = PlantBatch.single(RP, (0.0, 0.0)).concat(PlantBatch.single(RP, (0.0, 0.0)))
    cps = np.stack([_cp(), _cp(heading_switch="paper")])
    r = _run(CIRCLE, plants, cps, Q0, error_bound_m=1.0)
    m = r.metrics
    assert list(m["diverged"]) == [False, True]
    assert math.isinf(m["t_settle_1mm_s"][1]) and math.isinf(m["rms_error_m"][1])
    assert np.all(np.isfinite(r.final_state))  # the diverged sample was stopped, not NaN
    assert m["rms_error_m"][0] < 1e-4


@pytest.mark.parametrize("backend", [pytest.param("c", marks=NEEDS_CC), "numpy"])
def test_non_finite_values_are_detected_despite_fast_math(backend):
    """The C kernel is built with -ffast-math: NaN and inf are found from their bits.

    Sample 1's switching gain overflows, so its torque is infinite while its error is
    still a finite 2 cm: only the finiteness test can stop it, at the first instant.
    Sample 2 has no yaw inertia: its state turns NaN after the first period (with an
    error bound too large to catch it).
    """
    cps = np.tile(_cp(), (3, 1))
    cps[1, CONTROLLER_PARAM_NAMES.index("d1_max_Nm")] = 1e308
    params = np.tile(RP.as_vector(), (3, 1))
    params[2, 1] = params[2, 4] = 0.0  # yaw and wheel inertia: b2 = 1/0
    plants = PlantBatch(params, np.full((3, 2), 0.3))
    r = _run(CIRCLE, plants, cps, Q0, duration_s=0.1, error_bound_m=1e300,
                       backend=backend)
    m = r.metrics
    assert r.backend == backend
    assert list(m["diverged"]) == [False, True, True]
    assert list(m["diverged_at_s"]) == [math.inf, 0.0, 1e-3]
    assert np.array_equal(r.final_state[1], Q0)  # stopped before its first step
    assert np.all(np.isfinite(r.final_state[0])) and m["final_error_m"][0] < 0.03
    assert math.isinf(m["rms_error_m"][1]) and math.isinf(m["final_error_m"][2])


def test_zero_order_hold_at_camera_rate():
    """A 1/30 s controller with 1 ms plant steps still converges (boundary layer)."""
    cp = _cp(boundary_layer=(0.02, 0.05), control_period_s=1 / 30)
    r = _run(CIRCLE, PlantBatch.single(RP, (0.0, 0.0)), cp, Q0,
                       control_period_s=1 / 30, step_s=1 / 300)
    assert not r.metrics["diverged"][0]
    assert r.metrics["t_settle_1cm_s"][0] < 5.0
    # the step must divide the control period
    with pytest.raises(SimulationError, match="does not divide"):
        _run(CIRCLE, PlantBatch.single(RP), cp, Q0, control_period_s=1 / 30,
                       step_s=0.007)


def test_settle_time_semantics_and_trace():
    r = _run(CIRCLE, PlantBatch.single(RP, (0.3, 0.3)), _cp(), Q0, record=True)
    err = r.trace.channels["error_m"][:, 0]
    t = r.trace.t_s
    t1 = r.metrics["t_settle_1mm_s"][0]
    assert np.all(err[t >= t1 - 1e-12] <= 1e-3)
    assert err[t < t1 - 1e-9][-1] > 1e-3
    assert r.trace.channels["x_m"].shape == (20000, 1)


def test_inputs_are_not_modified_and_shapes_checked():
    q0 = Q0.copy()
    _run(CIRCLE, PlantBatch.single(RP), _cp(), q0, duration_s=0.5)
    assert np.array_equal(q0, Q0)
    with pytest.raises(SimulationError, match="initial_state"):
        _run(CIRCLE, PlantBatch.single(RP), _cp(), np.zeros(4))


@pytest.mark.parametrize("backend", ["auto", "numpy"])
def test_a_sample_does_not_depend_on_its_position_in_the_batch(backend):
    """Bitwise: the same sample alone, 3rd of 7, 13th of 21 (2 threads) gives one result."""
    plants = BOX.sample(21, np.random.default_rng(11), RP)
    cp = _cp()
    kw = dict(duration_s=6.0, backend=backend, threads=2)
    full = _run(CIRCLE, plants, cp, Q0, **kw)
    part = _run(CIRCLE, PlantBatch(plants.params[10:17], plants.disturbance_Nm[10:17]),
                          cp, Q0, **kw)
    alone = _run(CIRCLE, PlantBatch(plants.params[12:13],
                                              plants.disturbance_Nm[12:13]), cp, Q0, **kw)
    for name in ("rms_error_m", "t_settle_1mm_s", "torque_variation_Nm_per_s"):
        assert full.metrics[name][12] == part.metrics[name][2] == alone.metrics[name][0], name
    assert np.array_equal(full.final_state[12], alone.final_state[0])


def test_falls_back_to_numpy_without_a_c_compiler(tmp_path):
    """With no compiler on PATH the simulator still runs, on its NumPy path."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    scenario = tmp_path / "s.toml"
    scenario.write_text("[simulation]\nduration_s = 0.3\nrms_after_s = 0.1\n")
    env = {k: v for k, v in os.environ.items() if k != "CC"}
    env["PATH"] = str(Path(sys.executable).parent)  # python only: no cc, no gcc
    env["WMR_OPT_CACHE"] = str(tmp_path / "cache")
    done = subprocess.run([sys.executable, "-m", "wmr_opt", "simulate", str(scenario), "--json"],
                          capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert out["backend"] == "numpy" and out["samples"] == 1
    assert not any((tmp_path / "cache").glob("*.so"))


@NEEDS_CC
def test_loading_the_kernel_keeps_subnormal_numbers():
    """The fast-math kernel must not switch the process to flush-to-zero (crtfastmath)."""
    import subprocess
    import sys

    code = ("import numpy as np\n"
            "from wmr_opt.sim.kernel import compiled_kernel\n"
            "assert compiled_kernel('nominal') is not None\n"
            "tiny = np.float64(2.0 ** -1070)\n"
            "print(float(tiny * np.float64(1.5)) > 0.0, float(np.nextafter(0.0, 1.0)) > 0.0)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert done.stdout.split() == ["True", "True"]
