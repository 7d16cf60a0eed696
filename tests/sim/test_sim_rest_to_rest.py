"""studies/rest_to_rest.toml: optimal timing through sharp corners, arriving at rest."""

from pathlib import Path

import numpy as np
import pytest

from wmr_opt.sim.scenario import load_scenario

STUDY = Path(__file__).resolve().parents[2] / "studies" / "rest_to_rest.toml"


@pytest.mark.slow
def test_rest_to_rest_plans_optimally_and_arrives_at_the_goal():
    scenario = load_scenario(STUDY)
    timing = scenario.resolved["reference"]["timing"]  # from the map's [timing]
    assert timing["method"] == "optimal" and timing["wheel_torque_limit_Nm"] == 20.0
    assert scenario.controller.wheel_torque_limit_Nm == 20.0
    ref = scenario.reference
    end = ref.evaluate(np.array([ref.duration_s]))
    assert abs(end.x[0][0] - 2.7) < 1e-9 and abs(end.y[0][0] - 0.3) < 1e-9
    assert abs(end.x[1][0]) < 1e-9 and abs(end.y[1][0]) < 1e-9  # at rest at the goal
    run = scenario.run(record=True)
    m = run.metrics
    assert not m["diverged"][0]
    assert m["arrived_at_s"][0] <= ref.duration_s + 1.0
    error = np.asarray(run.trace.channels["error_m"])
    assert error.max() <= 1e-2 and m["final_error_m"][0] <= 1e-2
    assert m["peak_wheel_torque_Nm"][0] <= 20.0 * (1 + 1e-12)
