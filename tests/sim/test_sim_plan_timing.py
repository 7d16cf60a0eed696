"""A planned reference timed optimally under the scenario's wheel limits ([reference.timing])."""

from pathlib import Path

import pytest

from wmr_opt.errors import ConfigError
from wmr_opt.sim.scenario import scenario_from_dict

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def _doc(**timing):
    return {"reference": {"kind": "plan", "map": "maps/paper_map.toml",
                          "timing": {"method": "optimal", **timing}},
            "initial": {"position_m": [0.25, 0.25], "heading_deg": 0.0},
            "controller": {"boundary_layer": [0.005, 0.01]},
            "disturbance": {"constant_Nm": [0.3, 0.3]},
            "simulation": {"duration_s": 45.0}}


@pytest.mark.slow
def test_optimal_timing_keeps_the_feed_forward_within_the_usable_torque():
    cruise = scenario_from_dict({**_doc(), "reference": {"kind": "plan",
                                                         "map": "maps/paper_map.toml"}},
                                STUDIES)
    fast = scenario_from_dict(_doc(wheel_torque_limit_Nm=20.0, max_speed_mps=0.2), STUDIES)
    # the time-optimal profile at twice the cruise speed limit is faster than cruising
    assert fast.reference.duration_s < cruise.reference.duration_s
    resolved = fast.resolved["reference"]["timing"]
    assert resolved["method"] == "optimal" and resolved["max_speed_mps"] == 0.2
    assert resolved["wheel_torque_limit_Nm"] == 20.0 and resolved["nominal"] is False
    again = scenario_from_dict(fast.resolved)  # the resolved scenario reads back the same
    assert again.reference.duration_s == pytest.approx(fast.reference.duration_s, rel=1e-12)
    m = fast.run().metrics
    assert not m["diverged"][0] and m["max_error_m"][0] < 1e-2


def test_bad_timing_keys_are_named():
    with pytest.raises(ConfigError, match=r"reference.timing.bogus: unknown key"):
        scenario_from_dict(_doc(bogus=1), STUDIES)
    with pytest.raises(ConfigError, match=r"timing.torque_reserve: expected"):
        scenario_from_dict(_doc(torque_reserve=1.5), STUDIES)
    with pytest.raises(ConfigError, match=r"reference.timing.method: expected one of"):
        scenario_from_dict(_doc(method="fastest"), STUDIES)
    line = {"reference": {"kind": "line", "timing": {"method": "optimal"}}}
    with pytest.raises(ConfigError, match=r"reference.timing: unknown key"):
        scenario_from_dict(line, STUDIES)
