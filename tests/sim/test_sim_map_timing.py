"""A plan reference takes its map's ``[timing]`` unless it gives ``[reference.timing]``."""

import pytest

from wmr_opt.sim.scenario import scenario_from_dict

MAP = """
bounds = [0, 0, 3, 2]
start = [0.3, 0.3]
goal = [2.7, 1.7]
start_heading_deg = 0.0
robot_radius_m = 0.12
obstacles = [[[0.8, 0.3], [1.2, 0.3], [1.2, 1.3], [0.8, 1.3]],
             [[1.8, 0.7], [2.2, 0.7], [2.2, 1.9], [1.8, 1.9]]]

[timing]
method = "optimal"
grid_points = 100
max_speed_mps = 0.2
max_jerk_mps3 = 0.0
"""


def _doc(**reference):
    return {"reference": {"kind": "plan", "map": "map.toml", **reference},
            "initial": {"position_m": [0.3, 0.3], "heading_deg": 0.0},
            "simulation": {"duration_s": 60.0}}


def test_plan_reference_falls_back_to_the_map_timing(tmp_path):
    (tmp_path / "map.toml").write_text(MAP)
    from_map = scenario_from_dict(_doc(), tmp_path)
    resolved = from_map.resolved["reference"]["timing"]
    assert resolved["method"] == "optimal" and resolved["grid_points"] == 100
    assert resolved["max_speed_mps"] == 0.2 and resolved["max_jerk_mps3"] == 0.0
    own = scenario_from_dict(_doc(timing={"method": "cruise"}), tmp_path)
    assert own.resolved["reference"]["timing"]["method"] == "cruise"
    # the map's 0.2 m/s optimal profile beats the map's 0.1 m/s cruise
    assert from_map.reference.duration_s < own.reference.duration_s
    again = scenario_from_dict(from_map.resolved)  # resolved scenarios keep the timing
    assert again.reference.duration_s == pytest.approx(from_map.reference.duration_s,
                                                       rel=1e-12)
