"""A map file's ``[timing]`` table: read, validated, and used by ``wmr-opt plan``."""

import json

import pytest
from click.testing import CliRunner

from wmr_opt.cli import cli
from wmr_opt.errors import ConfigError
from wmr_opt.planning.geometry import load_map, map_from_dict

MAP = """
bounds = [0, 0, 3, 2]
start = [0.3, 0.3]
goal = [2.7, 1.7]
robot_radius_m = 0.12
obstacles = [[[0.8, 0.3], [1.2, 0.3], [1.2, 1.3], [0.8, 1.3]],
             [[1.8, 0.7], [2.2, 0.7], [2.2, 1.9], [1.8, 1.9]]]
"""
TIMING = """
[timing]
method = "optimal"
grid_points = 120
max_speed_mps = 0.2
max_jerk_mps3 = 0.0
nominal = true
"""
BASE = {"bounds": [0, 0, 1, 1], "obstacles": [], "start": [0.1, 0.1], "goal": [0.9, 0.9]}


def test_map_timing_table_is_read(tmp_path):
    path = tmp_path / "map.toml"
    path.write_text(MAP + TIMING)
    timing = load_map(path).timing
    assert timing.method == "optimal" and timing.grid_points == 120 and timing.nominal
    assert timing.limits.max_speed_mps == 0.2 and timing.limits.max_jerk_mps3 == 0.0
    assert timing.limits.wheel_torque_limit_Nm == 20.0  # the TimingLimits default
    assert map_from_dict(BASE).timing is None


@pytest.mark.parametrize(("table", "message"), [
    ({"bogus": 1}, r"timing.bogus: unknown key \(known keys here: .*grid_points.*method"),
    ({"method": "fastest"}, r"^timing.method: expected one of"),
    ({"grid_points": 2}, r"^timing.grid_points: expected an integer >= 3"),
    ({"torque_reserve": 1.5}, r"^timing.torque_reserve: expected"),
    ({"max_speed_mps": -1}, r"^timing.max_speed_mps: expected"),
    (3, r"^timing: expected a table"),
])
def test_bad_map_timing_keys_are_named(table, message):
    with pytest.raises(ConfigError, match=message):
        map_from_dict({**BASE, "timing": table})


def _plan(tmp_path, text, *flags):
    path = tmp_path / "map.toml"
    path.write_text(text)
    res = CliRunner().invoke(cli, ["plan", str(path), "--json", "--sample-period-s", "0.5",
                                   *flags])
    assert res.exit_code == 0, res.output
    return json.loads(res.output)


def test_plan_uses_the_map_timing_and_flags_override_it(tmp_path):
    doc = _plan(tmp_path, MAP + TIMING)
    assert doc["timing"]["method"] == "optimal" and doc["timing"]["grid_points"] == 120
    assert doc["timing"]["robust_plants"] == 1  # nominal = true
    assert doc["timing"]["binding"]["speed"], "the map's 0.2 m/s should be reached"
    assert 0.15 < max(doc["samples"]["speed_mps"]) <= 0.2  # the promise, exactly (default: 0.1)
    slower = _plan(tmp_path, MAP + TIMING, "--max-speed-mps", "0.15", "--grid-points", "100")
    assert slower["timing"]["grid_points"] == 100
    assert max(slower["samples"]["speed_mps"]) <= 0.15
    assert slower["duration_s"] > doc["duration_s"]
    cruise = _plan(tmp_path, MAP + TIMING, "--timing", "cruise")
    assert cruise["timing"]["method"] == "cruise"
    assert _plan(tmp_path, MAP)["timing"]["method"] == "cruise"  # no [timing], no flag


def test_plan_names_a_bad_map_timing_key(tmp_path):
    path = tmp_path / "map.toml"
    path.write_text(MAP + "[timing]\nmax_sped_mps = 0.2\n")
    res = CliRunner().invoke(cli, ["plan", str(path), "--json"])
    assert res.exit_code == 2
    assert "timing.max_sped_mps: unknown key" in json.loads(res.output)["error"]["message"]
