import json

from click.testing import CliRunner

from wmr_opt.cli import cli

MAP = """
bounds = [0, 0, 3, 2]
start = [0.3, 0.3]
goal = [2.7, 1.7]
robot_radius_m = 0.12
obstacles = [[[0.8, 0.3], [1.2, 0.3], [1.2, 1.3], [0.8, 1.3]],
             [[1.8, 0.7], [2.2, 0.7], [2.2, 1.9], [1.8, 1.9]]]
"""


def write(tmp_path, text, name="map.toml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_plan_json_output(tmp_path):
    res = CliRunner().invoke(cli, ["plan", write(tmp_path, MAP), "--json",
                                   "--sample-period-s", "0.5"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.output)
    assert doc["path"][0] == [0.3, 0.3] and doc["path"][-1] == [2.7, 1.7]
    assert doc["smoothed_length_m"] >= doc["length_m"] - 1e-9
    assert doc["min_clearance_m"] >= 0.0
    assert doc["graph"]["vertices"] > 0 and doc["graph"]["edges"] > 0
    t = doc["samples"]["t_s"]
    assert t[0] == 0.0 and abs(t[-1] - doc["duration_s"]) < 1e-12
    assert len(doc["samples"]["x_m"]) == len(t) == len(doc["samples"]["heading_rad"])
    assert abs(doc["samples"]["x_m"][-1] - 2.7) < 1e-12


def test_plan_plot_and_text(tmp_path):
    out = tmp_path / "fig.png"
    res = CliRunner().invoke(cli, ["plan", write(tmp_path, MAP), "--plot", str(out)])
    assert res.exit_code == 0, res.output
    assert "shortest path" in res.output
    assert out.stat().st_size > 10_000


def test_plan_errors_exit_codes(tmp_path):
    inside = MAP.replace("goal = [2.7, 1.7]", "goal = [1.0, 1.0]")
    res = CliRunner().invoke(cli, ["plan", write(tmp_path, inside), "--json"])
    assert res.exit_code == 2
    err = json.loads(res.output)["error"]
    assert err["type"] == "GeometryError" and "goal" in err["message"]
    assert "obstacle 0" in err["message"]
    too_big = MAP.replace("robot_radius_m = 0.12", "robot_radius_m = 0.32")
    res = CliRunner().invoke(cli, ["plan", write(tmp_path, too_big)])
    assert res.exit_code == 2  # the start itself is no longer free
    assert res.output.startswith("wmr-opt: error: start (0.3, 0.3) lies outside the free")
    assert "shrunk by 0.32 m" in res.output and len(res.output.splitlines()) == 1
    # a wall across the whole workspace: both ends free, no path between them
    walled = MAP.replace("obstacles = [", "obstacles = [[[1.4, 0.0], [1.6, 0.0], [1.6, 2.0], "
                                          "[1.4, 2.0]],\n             ")
    res = CliRunner().invoke(cli, ["plan", write(tmp_path, walled), "--json"])
    assert res.exit_code == 3, res.output
    err = json.loads(res.output)["error"]
    assert err["type"] == "NoPathError" and "goal" in err["message"]
    typo = MAP + "\nrobot_radius = 0.1\n"
    res = CliRunner().invoke(cli, ["plan", write(tmp_path, typo)])
    assert res.exit_code == 2 and "robot_radius" in res.output
    pocket = """
bounds = [0, 0, 5, 5]
start = [0.5, 0.5]
goal = [2.5, 2.5]
obstacles = [[[1, 1], [4, 1], [4, 1.2], [1, 1.2]], [[1, 3.8], [4, 3.8], [4, 4], [1, 4]],
             [[1, 1], [1.2, 1], [1.2, 4], [1, 4]], [[3.8, 1], [4, 1], [4, 4], [3.8, 4]]]
"""
    res = CliRunner().invoke(cli, ["plan", write(tmp_path, pocket), "--json"])
    assert res.exit_code == 3
    assert json.loads(res.output)["error"]["type"] == "NoPathError"


def test_plan_optimal_timing_json(tmp_path):
    args = ["plan", write(tmp_path, MAP), "--json", "--sample-period-s", "0.25",
            "--timing", "optimal", "--grid-points", "200", "--max-jerk-mps3", "0",
            "--max-speed-mps", "0.2"]
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 0, res.output
    doc = json.loads(res.output)
    timing = doc["timing"]
    assert timing["method"] == "optimal" and timing["grid_points"] == 200
    assert timing["solve_s"] > 0 and timing["robust_plants"] == 64
    assert abs(timing["duration_s"] - doc["duration_s"]) < 1e-12
    assert set(timing["binding"]) >= {"speed", "tangential_accel", "lateral_accel",
                                      "wheel_speed", "wheel_torque"}
    assert timing["binding"]["speed"], "0.2 m/s should be reached on this map"
    samples = doc["samples"]
    n = len(samples["t_s"])
    for key in ("arc_length_m", "curvature_per_m", "speed_mps", "accel_mps2",
                "wheel_torque_Nm"):
        assert len(samples[key]) == n, key
    assert samples["speed_mps"][0] == 0.0 and samples["speed_mps"][-1] == 0.0
    assert max(samples["speed_mps"]) <= 0.2
    assert abs(samples["arc_length_m"][-1] - doc["smoothed_length_m"]) < 1e-3
    assert all(len(pair) == 2 for pair in samples["wheel_torque_Nm"])
    assert abs(samples["x_m"][-1] - 2.7) < 1e-9
    # cruise (the default) is the planner's timing, reported as such
    res = CliRunner().invoke(cli, ["plan", write(tmp_path, MAP), "--json"])
    cruise = json.loads(res.output)
    assert cruise["timing"]["method"] == "cruise"
    assert cruise["duration_s"] > doc["duration_s"]


def test_plan_optimal_timing_errors_name_the_flag(tmp_path):
    path = write(tmp_path, MAP)
    res = CliRunner().invoke(cli, ["plan", path, "--json", "--timing", "optimal",
                                   "--wheel-torque-limit-Nm", "0.6", "--grid-points", "50"])
    assert res.exit_code == 2
    err = json.loads(res.output)["error"]
    assert err["type"] == "ConfigError"
    assert "--wheel-torque-limit-Nm" in err["message"] and "disturbance" in err["message"]
    res = CliRunner().invoke(cli, ["plan", path, "--timing", "optimal",
                                   "--torque-reserve", "1.2"])
    assert res.exit_code == 2 and "--torque-reserve" in res.output
    res = CliRunner().invoke(cli, ["plan", path, "--timing", "fastest"])
    assert res.exit_code == 2
    # the nominal plant has no disturbance: the same limit is feasible
    res = CliRunner().invoke(cli, ["plan", path, "--timing", "optimal", "--nominal",
                                   "--wheel-torque-limit-Nm", "0.6", "--grid-points", "100",
                                   "--max-jerk-mps3", "0"])
    assert res.exit_code == 0, res.output
    assert "optimal timing" in res.output


def test_plan_optimal_timing_from_scenario(tmp_path):
    scenario = write(tmp_path, """
[robot]
mass_kg = 25.0
[uncertainty]
d_max_Nm = [0.1, 0.1]
[controller]
wheel_torque_limit_Nm = 0.2
[reference]
kind = "line"
""", "scenario.toml")
    res = CliRunner().invoke(cli, ["plan", write(tmp_path, MAP), "--json", "--timing",
                                   "optimal", "--scenario", scenario, "--torque-reserve",
                                   "0.1", "--grid-points", "150", "--max-jerk-mps3", "0"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.output)
    # 0.18 N m usable binds; 0.27 N m bound only at the curvature steps the G2 repairs removed
    assert doc["timing"]["binding"]["wheel_torque"], "0.18 N m usable should bind"


TIGHT = """bounds = [0.0, 0.0, 2.5, 3.0]
start = [0.3, 1.6]
goal = [2.2, 0.3]
robot_radius_m = 0.0
clearance_m = 0.0
obstacles = [[[0.5, 0.0], [1.0, 0.0], [1.0, 1.0], [0.5, 1.0]],
             [[1.05, 0.8], [1.55, 0.8], [1.55, 3.0], [1.05, 3.0]]]
"""


def test_cli_and_pipeline_give_the_same_reference_where_optimal_does_not_apply(tmp_path):
    """A plan with stops under --timing optimal: cruise timing, reported as such, in both."""
    import dataclasses

    from wmr_opt.model.params import RobotParams, UncertaintyBox
    from wmr_opt.pipeline.stages.plan import plan_and_time
    from wmr_opt.planning.geometry import load_map
    from wmr_opt.planning.timing import PlanTiming, sample_trajectory

    path = write(tmp_path, TIGHT)
    res = CliRunner().invoke(cli, ["plan", path, "--json", "--timing", "optimal",
                                   "--sample-period-s", "0.2"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.output)
    assert doc["smoothing"] == "stops" and doc["stops"]
    assert doc["timing"]["method"] == "cruise"  # what was applied, not what was asked
    timing = dataclasses.replace(PlanTiming(), method="optimal")
    result, report, _s = plan_and_time(load_map(path), timing, RobotParams(),
                                       UncertaintyBox())
    assert report.method == "cruise"
    assert doc["duration_s"] == result.trajectory.duration_s
    samples = sample_trajectory(result.trajectory, 0.2)
    assert doc["samples"]["x_m"] == samples["x_m"] and doc["samples"]["t_s"] == samples["t_s"]
