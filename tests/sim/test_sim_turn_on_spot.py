"""A plan that starts with a turn on the spot: rest -> turn -> rest at t = 0 (issue 22).

A 30 cm corridor with the start heading 150 degrees away from the way to the goal leaves
no room for a lead-in loop of radius 1 / kappa_max = 0.1 m, so the planner turns on the
spot at the start (a stop at arc length 0). While the reference rests, the tracking law's
commanded velocity ``p = -gamma e`` is the position error's alone and its speed target
``|p|`` is unsigned: a robot that a forward disturbance pushes a fraction of a millimetre
ahead drives further ahead (``|e|`` grows like ``exp(gamma t)``) until ``|p|`` enters the
heading blend against ``phi_r``, where the heading target flips by pi (6.8e9 N m on this
plan before the fix). The reference table now asks the law to hold the pose (the arrival
mode: signed speed target, reference heading) during the turn and until the next leg
reaches half its cruise speed (:meth:`wmr_opt.trajectory.Trajectory.holds`).
"""

import dataclasses
import math

import numpy as np
import pytest

from wmr_opt.sim.batch import reference_table
from wmr_opt.sim.scenario import scenario_from_dict
from wmr_opt.trajectory import StopsTrajectory, Trajectory, wrap_angle

SPEED, ACCEL, KAPPA, TORQUE_LIMIT = 0.1, 0.05, 10.0, 20.0
MAP = """name = "corridor"
bounds = [0.0, 0.0, 1.0, 0.3]
start = [0.15, 0.15]
goal = [0.8, 0.15]
start_heading_deg = 150.0
robot_radius_m = 0.0
clearance_m = 0.0
speed_mps = 0.1
max_accel_mps2 = 0.05
max_curvature_per_m = 10.0
obstacles = []
"""


@pytest.fixture(scope="module")
def corridor(tmp_path_factory):
    """The corridor plan with the paper robot's 20 N m wheel limit and a forward push."""
    folder = tmp_path_factory.mktemp("corridor")
    (folder / "corridor.toml").write_text(MAP)
    data = {"reference": {"kind": "plan", "map": "corridor.toml"},
            "initial": {"position_m": [0.15, 0.15], "heading_deg": 150.0},
            "controller": {"boundary_layer": [0.005, 0.01],
                           "wheel_torque_limit_Nm": TORQUE_LIMIT},
            "disturbance": {"constant_Nm": [0.3, 0.3]},
            "simulation": {"duration_s": 17.0, "rms_after_s": 5.0}}
    scenario = scenario_from_dict(data, folder)
    end = scenario.reference.duration_s + 1.5
    return dataclasses.replace(scenario, simulation=dataclasses.replace(
        scenario.simulation, duration_s=end))


def test_the_plan_starts_with_a_turn_on_the_spot_and_the_law_holds_through_it(corridor):
    traj = corridor.reference
    assert isinstance(traj, StopsTrajectory) and len(traj.stops) == 1
    stop = traj.stops[0]
    assert stop.arc_length_m == 0.0 and stop.position_m == (0.15, 0.15)
    assert stop.turn_rad == pytest.approx(-math.radians(150.0), abs=1e-9)
    prof = traj.profile
    turn_end = prof.leg_starts_s[0]
    assert turn_end == pytest.approx(traj.turns_s[0]) and turn_end > 1.0
    half_ramp = turn_end + prof.legs[0].ramp_s / 2
    t = np.linspace(0.0, traj.duration_s + 1.0, 4001)
    table, ref = reference_table(traj, t)
    flag = table[:, 11]
    # the law holds the pose from t = 0 through the turn and the first half ramp (the
    # reference speed is then half the cruise speed), tracks after, holds at the goal
    np.testing.assert_array_equal(flag, ((t <= half_ramp) | (t >= traj.duration_s)))
    turning = t < turn_end
    assert np.all(ref.speed_mps[turning] == 0.0) and np.any(np.abs(ref.phi[1][turning]) > 0.5)
    at_switch = np.argmin(np.abs(t - half_ramp))
    assert ref.speed_mps[at_switch] == pytest.approx(SPEED / 2, rel=0.01)


def _turn_metrics(run, traj: Trajectory) -> dict[str, float]:
    ch, t = run.trace.channels, run.trace.t_s
    ref = traj.evaluate(t)
    turning = t < traj.profile.leg_starts_s[0]
    heading_error = np.abs(wrap_angle(ch["phi_rad"][:, 0] - ref.phi[0]))
    return {"turn_heading_error_rad": float(np.max(heading_error[turning])),
            "heading_error_rad": float(np.max(heading_error[t <= traj.duration_s])),
            "turn_speed_mps": float(np.max(np.abs(ch["v_mps"][turning, 0])))}


def test_the_law_tracks_a_start_turn_from_rest_to_rest_within_the_wheel_limits(corridor):
    from wmr_opt.model.params import RobotParams

    traj = corridor.reference
    runs = {backend: corridor.run(record=True, backend=backend) for backend in ("c", "numpy")}
    for backend, run in runs.items():
        m = {k: float(v[0]) for k, v in run.metrics.items()}
        assert not m["diverged"] and m["saturation_fraction"] == 0.0, backend
        # measured: 3.9 N m at the hand-over to the tracking law (before the fix, 6.8e9 N m
        # without a limit, and saturated and lost with it)
        assert m["peak_wheel_torque_Nm"] <= 0.25 * TORQUE_LIMIT, backend
        assert m["max_error_m"] <= 1e-3, backend  # measured 0.49 mm
        assert traj.duration_s <= m["arrived_at_s"] <= traj.duration_s + 1.0, backend
        assert m["final_error_m"] <= 1e-3, backend
        turn = _turn_metrics(run, traj)
        assert turn["turn_heading_error_rad"] < 0.01, backend  # the heading is followed
        assert turn["heading_error_rad"] < 0.05, backend
        assert turn["turn_speed_mps"] < 1e-3, backend  # on the spot
        ch = run.trace.channels
        v, w = ch["v_mps"][:, 0], ch["w_radps"][:, 0]
        robot = RobotParams()
        wheel = (np.abs(v) + robot.half_track_m * np.abs(w)) / robot.wheel_radius_m
        assert np.max(wheel) <= 1.05 * SPEED * (1 + robot.half_track_m * KAPPA) / \
            robot.wheel_radius_m, backend
        assert abs(v[-1]) < 1e-3 and abs(w[-1]) < 1e-2, backend  # at rest at the goal
    # the two back ends run the same law: the same run to rounding
    c, p = runs["c"], runs["numpy"]
    for name in ("x_m", "y_m", "phi_rad", "v_mps", "w_radps"):
        assert np.max(np.abs(c.trace.channels[name][:, 0] - p.trace.channels[name][:, 0])) \
            < 1e-9, name
    for name in ("peak_wheel_torque_Nm", "max_error_m", "final_error_m", "arrived_at_s"):
        np.testing.assert_allclose(c.metrics[name], p.metrics[name], rtol=1e-9, err_msg=name)


class _TrackedThroughTheTurn(StopsTrajectory):
    """The same plan with the law left in its tracking mode while the reference rests."""

    def holds(self, t_s):
        return Trajectory.holds(self, t_s)


def test_without_the_hold_the_tracking_law_loses_the_robot_during_the_turn(corridor):
    traj = corridor.reference
    tracked = _TrackedThroughTheTurn(traj.path, traj.stops, SPEED, ACCEL, SPEED * KAPPA,
                                     SPEED**2 * 100.0)
    assert tracked.duration_s == traj.duration_s
    unlimited = dataclasses.replace(corridor.controller, wheel_torque_limit_Nm=0.0)
    run = dataclasses.replace(corridor, reference=tracked, controller=unlimited).run(
        record=True, backend="c")
    # the cause: the position error grows at the rate gamma while the reference rests,
    # then the heading target flips by pi and the law asks for an absurd torque
    assert float(run.metrics["peak_wheel_torque_Nm"][0]) > 1e3  # measured 6.8e9 N m
    assert _turn_metrics(run, tracked)["heading_error_rad"] > 3.0


def test_the_polyline_driven_with_stops_holds_through_its_turns_too(tmp_path):
    """The smoother's last fallback turns on the spot at the start and at each corner
    (StopAndTurnTrajectory, with its own profile): the same hold, the same law."""
    from wmr_opt.planning.geometry import build_free_space, map_from_dict
    from wmr_opt.planning.pipeline import reference_of
    from wmr_opt.planning.smoothing import smooth
    from wmr_opt.planning.smoothing.stop_and_turn import StopAndTurnTrajectory

    free = build_free_space((0.0, 0.0, 1.0, 1.0), [], 0.0)
    out = smooth(np.array([[0.0, 0.5], [0.0, 0.9], [0.4, 0.9]]), free,
                 start_heading_rad=np.pi)
    plan_map = map_from_dict({"bounds": [0, 0, 1, 1], "obstacles": [], "start": [0, 0.5],
                              "goal": [0.4, 0.9], "start_heading_deg": 180.0})
    traj = reference_of(out, plan_map, SPEED, ACCEL)
    assert isinstance(traj, StopAndTurnTrajectory) and np.all(traj.turns_s > 1.0)
    prof = traj.profile
    halves = prof.leg_starts_s + np.array([leg.ramp_s for leg in prof.legs]) / 2
    t = np.linspace(0.0, traj.duration_s, 2001)
    ends = prof.leg_starts_s + np.array([leg.duration_s for leg in prof.legs])
    expected = (t <= halves[0]) | ((t >= ends[0]) & (t <= halves[1])) | (t >= ends[1])
    np.testing.assert_array_equal(traj.holds(t), expected)
    data = {"initial": {"position_m": [0.0, 0.5], "heading_deg": 180.0},
            "controller": {"boundary_layer": [0.005, 0.01],
                           "wheel_torque_limit_Nm": TORQUE_LIMIT},
            "disturbance": {"constant_Nm": [0.3, 0.3]},
            "simulation": {"duration_s": traj.duration_s + 1.5, "rms_after_s": 1.0}}
    scenario = dataclasses.replace(scenario_from_dict(data, tmp_path), reference=traj)
    m = {k: float(v[0]) for k, v in scenario.run(backend="c").metrics.items()}
    # measured 3.5 N m and 0.41 mm (tracked through the turns: 5.9e9 N m, 13 mm)
    assert not m["diverged"] and m["saturation_fraction"] == 0.0
    assert m["peak_wheel_torque_Nm"] <= 0.25 * TORQUE_LIMIT
    assert m["max_error_m"] <= 1e-3
    assert traj.duration_s <= m["arrived_at_s"] <= traj.duration_s + 1.0


def test_the_start_turn_holds_over_the_uncertainty_box(corridor):
    """64 plants and constant disturbances drawn from the scenario's box (the first is
    the scenario's): every one turns, drives and arrives within the wheel limit."""
    draws = dataclasses.replace(corridor.samples, count=64, seed=3)
    m = dataclasses.replace(corridor, samples=draws).run(record=False, backend="c").metrics
    end = corridor.reference.duration_s
    assert not np.any(m["diverged"]) and np.all(m["saturation_fraction"] == 0.0)
    assert np.max(m["peak_wheel_torque_Nm"]) <= 0.5 * TORQUE_LIMIT  # measured 7.1 N m
    assert np.max(m["max_error_m"]) <= 2e-3  # measured 0.81 mm
    assert np.all((m["arrived_at_s"] >= end) & (m["arrived_at_s"] <= end + 1.0))
