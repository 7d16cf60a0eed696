"""From rest to rest on a planned path: the heading blend and the arrival mode in runs."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from wmr_opt.sim.batch import law_variant, reference_table
from wmr_opt.sim.references import PlanReference
from wmr_opt.sim.scenario import load_scenario, scenario_from_dict

PAPER = Path(__file__).resolve().parents[2] / "studies" / "paper.toml"
MAP = """name = "short"
bounds = [0.0, 0.0, 1.2, 1.0]
start = [0.15, 0.15]
goal = [1.0, 0.8]
start_heading_deg = 0.0
robot_radius_m = 0.05
clearance_m = 0.01
speed_mps = 0.1
max_accel_mps2 = 0.05
max_curvature_per_m = 10.0
obstacles = [[[0.45, 0.3], [0.7, 0.3], [0.7, 0.55], [0.45, 0.55]]]
"""


@pytest.fixture(scope="module")
def short_plan(tmp_path_factory):
    """A plan_tracking.toml-like scenario on a short map (about 15 s of reference)."""
    folder = tmp_path_factory.mktemp("short")
    (folder / "short_map.toml").write_text(MAP)
    data = {"reference": {"kind": "plan", "map": "short_map.toml"},
            "initial": {"position_m": [0.15, 0.15], "heading_deg": 0.0},
            "controller": {"boundary_layer": [0.005, 0.01]},
            "disturbance": {"constant_Nm": [0.3, 0.3]},
            "simulation": {"duration_s": 19.0, "rms_after_s": 5.0}}
    return scenario_from_dict(data, folder)


def _run(scenario, **controller):
    ctrl = dataclasses.replace(scenario.controller, **controller)
    return dataclasses.replace(scenario, controller=ctrl).run(record=True)


def _peak(result, mask):
    ch = result.trace.channels
    return float(np.max(np.maximum(np.abs(ch["tau1_Nm"][mask, 0]),
                                   np.abs(ch["tau2_Nm"][mask, 0]))))


def test_start_from_rest_and_arrival_on_a_planned_path(short_plan):
    end = short_plan.reference.duration_s
    new = _run(short_plan)
    old = _run(short_plan, heading_blend_speed_mps=0.0, arrival_position_tol_m=0.0)
    t = new.trace.t_s
    start = t < 2.0
    # the start from rest: today's law chases the direction of a vanishing p
    assert _peak(old, start) > 100.0
    assert _peak(new, start) < 2.0
    assert float(new.metrics["max_error_m"][0]) < 1e-3
    assert float(np.max(new.trace.channels["error_m"][:, 0])) < 1e-2  # from the start on
    # the arrival: finite, after the reference stopped, and the goal is held quietly
    arrived = float(new.metrics["arrived_at_s"][0])
    assert end <= arrived < end + 1.0
    assert math.isinf(float(old.metrics["arrived_at_s"][0]))
    after = t >= arrived
    ch = new.trace.channels
    variation = (np.abs(np.diff(ch["tau1_Nm"][after, 0])).sum()
                 + np.abs(np.diff(ch["tau2_Nm"][after, 0])).sum()) / (t[-1] - arrived)
    assert variation < 5.0  # N m/s; today's law chatters at ~1e6 N m/s at the goal
    assert _peak(new, after) < 2.0 and _peak(old, t >= end) > 100.0
    s1_switches = np.count_nonzero(np.diff(np.sign(ch["s1_mps"][after, 0])))
    assert s1_switches / (t[-1] - arrived) < 5.0  # per second
    assert float(ch["error_m"][-1, 0]) < 2e-3


def test_arrived_at_is_inf_without_a_stop():
    sc = load_scenario(PAPER)
    sc = dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation, duration_s=2.0,
                                                                rms_after_s=1.0))
    assert math.isinf(float(sc.run().metrics["arrived_at_s"][0]))


def test_blend_off_runs_todays_law():
    """With the blend off (and a reference that never stops) the batch runs the law variant
    without blend and arrival: today's law instruction for instruction (see
    tests/control/test_control_lowspeed.py), so its results are bit-identical."""
    sc = load_scenario(PAPER)
    off = dataclasses.replace(sc.controller, heading_blend_speed_mps=0.0)
    t = np.arange(100) * 1e-3
    table, _ = reference_table(sc.reference, t)
    assert table.shape == (100, 12)
    assert law_variant(sc.controller_parameters(off), table) == (False, False)
    assert law_variant(sc.controller_parameters(), table) == (True, False)
    stopped, _ = reference_table(sc.reference, t + sc.reference.duration_s)
    assert np.all(stopped[:, 11] == 1.0)
    assert law_variant(sc.controller_parameters(off), stopped) == (False, True)


def test_reference_table_carries_phi_r(short_plan):
    t = np.linspace(0.0, short_plan.reference.duration_s + 1.0, 50)
    table, ref = reference_table(short_plan.reference, t)
    assert np.array_equal(table[:, 8:11], ref.phi[:3].T)
    assert np.array_equal(table[:, 11], (t >= short_plan.reference.duration_s).astype(float))


def test_plan_reference_starts_from_the_robots_pose(tmp_path):
    (tmp_path / "m.toml").write_text(MAP)
    spec = PlanReference(map=str(tmp_path / "m.toml"))
    traj = spec.trajectory(10.0, start_pose=(0.2, 0.12, 0.4))
    r = traj.evaluate(np.array([0.0]))
    assert (r.x[0][0], r.y[0][0]) == pytest.approx((0.2, 0.12), abs=1e-12)
    assert r.phi[0][0] == pytest.approx(0.4, abs=1e-9)
    default = spec.trajectory(10.0).evaluate(np.array([0.0]))
    assert (default.x[0][0], default.y[0][0]) == pytest.approx((0.15, 0.15), abs=1e-12)
    assert default.phi[0][0] == pytest.approx(0.0, abs=1e-9)


def test_arrival_metric_agrees_between_back_ends():
    from wmr_opt.control.smc import CONTROLLER_PARAM_NAMES, SMCConfig
    from wmr_opt.model.params import PlantBatch, RobotParams, UncertaintyBox
    from wmr_opt.sim.batch import BatchInputs, RunSettings, simulate_batch
    from wmr_opt.trajectory import WaypointTrajectory

    traj = WaypointTrajectory(np.array([[0.0, 0.0], [0.04, 0.03]]), 0.1, 0.05)
    cp = SMCConfig(boundary_layer=(0.005, 0.01)).parameter_vector(RobotParams(),
                                                                   UncertaintyBox())
    plants = PlantBatch(np.array([RobotParams().as_vector()] * 2), np.array([[0.3, 0.3]] * 2))
    cps = np.stack([cp, cp])
    cps[1, CONTROLLER_PARAM_NAMES.index("arrival_position_tol_m")] = 0.0  # mode off
    q0 = np.array([0.0, 0.0, math.atan2(0.03, 0.04), 0.0, 0.0])
    settings = RunSettings(duration_s=traj.duration_s + 1.0, rms_after_s=0.5)
    out = {b: simulate_batch(traj, BatchInputs(plants, cps, q0), settings, backend=b).metrics
           for b in ("c", "numpy")}
    for metrics in out.values():
        assert traj.duration_s <= metrics["arrived_at_s"][0] < traj.duration_s + 0.5
        assert math.isinf(metrics["arrived_at_s"][1])
    assert out["c"]["arrived_at_s"][0] == out["numpy"]["arrived_at_s"][0]
