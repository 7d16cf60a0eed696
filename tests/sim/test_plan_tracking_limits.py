"""The shipped rest-to-rest scenarios stay within +-20 N m (issue 10's done criteria)."""

import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest

from wmr_opt.sim.scenario import scenario_from_dict
from wmr_opt.study.evaluate import evaluate_on_vertices

STUDIES = Path(__file__).resolve().parents[2] / "studies"


@pytest.mark.slow
@pytest.mark.parametrize("name", ["plan_tracking", "rest_to_rest"])
def test_planned_scenarios_stay_within_the_motors_at_every_vertex(name):
    doc = tomllib.loads((STUDIES / f"{name}.toml").read_text())
    assert doc["controller"]["wheel_torque_limit_Nm"] == 20.0
    unlimited = copy.deepcopy(doc)
    unlimited["controller"]["wheel_torque_limit_Nm"] = 0.0  # the torque *demanded*
    for data in (unlimited, doc):
        scenario = scenario_from_dict(data, STUDIES)
        run = scenario.run(record=True)
        m = {k: float(v[0]) for k, v in run.metrics.items()}
        vertices = evaluate_on_vertices(scenario, [{}], {})[0]["metrics"]
        for metrics in ({k: [v] for k, v in m.items()}, vertices):
            assert max(metrics["peak_wheel_torque_Nm"]) <= 20.0
            assert max(metrics["saturation_fraction"]) == 0.0
            assert not any(metrics["diverged"])
            assert max(metrics["t_settle_1cm_s"]) == 0.0  # within 1 cm throughout
            assert max(metrics["t_settle_1mm_s"]) <= 1.0  # within 1 mm after the start
            assert max(metrics["arrived_at_s"]) <= scenario.reference.duration_s + 1.0
        # no chattering at the goal: the held torque barely moves once arrived
        t, tau = run.trace.t_s, run.trace.channels["tau1_Nm"][:, 0]
        held = tau[t > m["arrived_at_s"] + 0.05]
        assert held.size > 1000 and np.max(np.abs(np.diff(held))) < 0.01
