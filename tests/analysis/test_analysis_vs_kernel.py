"""The linear prediction against the simulator's C kernel (wmr_opt.sim's camera loop).

Lives in the tests: the analysis layer cannot import the simulator. The kernel holds no
torque until the first frame arrives, so these checks use d = 0 (the steady torque is then
zero too, and the run starts exactly at the perturbed steady state).
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from wmr_opt.analysis.border import largest_latency
from wmr_opt.analysis.check import check_points
from wmr_opt.analysis.margins import loop_margins
from wmr_opt.commands.analyze import kernel_simulator, problem_of
from wmr_opt.model.params import PlantBatch
from wmr_opt.sim.measurement import MeasurementModel
from wmr_opt.sim.scenario import load_scenario

PAPER = Path(__file__).resolve().parents[2] / "studies" / "paper.toml"


@pytest.mark.parametrize("period_s", [0.04, 0.02])
def test_kernel_agrees_with_the_prediction_away_from_the_border(period_s, nominal,
                                                                paper_problem):
    """Points at 0.6x and 1.4x the predicted border latency, two boundary layers.

    Without prediction only: with ``predict`` the kernel re-evaluates the law every control
    period on the dead-reckoned estimate, which is not the held-torque loop analysed here.
    """
    zero = np.zeros(2)
    problem = paper_problem(period_s, 0.0).with_plants(PlantBatch.single(nominal, (0.0, 0.0)))
    points = []
    for scale in (0.5, 2.0):
        border = largest_latency(problem.with_layer_scale(scale), 1.0, max_latency_s=0.2)
        assert border.bracketed and border.window_start == 0.0
        # the kernel rounds the latency to its 1 ms tick
        points += [(round(0.6 * border.value, 3), scale), (round(1.4 * border.value, 3), scale)]
    results = check_points(problem, nominal.as_vector(), zero, points, perturbation_m=1e-5,
                           duration_s=8.0, simulator=kernel_simulator)
    assert [r["predicted_stable"] for r in results] == [True, False] * 2
    for r in results:
        assert r["simulated"] == ("stable" if r["predicted_stable"] else "unstable"), r


def test_issue_example_in_the_kernel():
    """The paper scenario at 25 Hz / 40 ms: analysed unstable, and the kernel loses the robot."""
    sc = load_scenario(PAPER)
    sc = dataclasses.replace(
        sc, controller=dataclasses.replace(sc.controller, boundary_layer=(0.1, 0.3)),
        measurement=MeasurementModel(camera_rate_hz=25.0, latency_s=0.04),
        simulation=dataclasses.replace(sc.simulation, error_bound_m=0.5))
    problem, notes = problem_of(sc)
    assert problem.timing.period_s == pytest.approx(0.04) and notes == []
    loop = problem.linearize(sc.robot.as_vector(), np.array(sc.disturbance.constant_Nm))
    assert not loop_margins(loop).stable
    assert sc.run(record=False).metrics["diverged"][0]
    faster = dataclasses.replace(sc, measurement=MeasurementModel(camera_rate_hz=60.0))
    problem, _ = problem_of(faster)
    loop = problem.linearize(sc.robot.as_vector(), np.array(sc.disturbance.constant_Nm))
    assert loop_margins(loop).min_gain_margin > 2.0
    metrics = faster.run(record=False).metrics
    assert not metrics["diverged"][0] and metrics["rms_error_m"][0] < 3e-3


def test_kernel_prediction_is_the_multirate_loop(nominal, paper_problem):
    """With predict the kernel runs the law every tick on the carried estimate: the
    multi-rate linearisation (analysis.multirate) predicts its border."""
    zero = np.zeros(2)
    problem = paper_problem(0.04, 0.0, predict=True)
    problem = dataclasses.replace(problem, timing=dataclasses.replace(problem.timing,
                                                                      law_period_s=0.001))
    plant = problem.box.vertices(nominal).params[5]  # lighter than the model
    problem = problem.with_plants(PlantBatch(plant[None], zero[None]))
    border = largest_latency(problem.with_layer_scale(0.5), 1.0, max_latency_s=0.4)
    assert border.bracketed and 0.12 < border.value < 0.2
    points = [(round(0.6 * border.value, 3), 0.5), (round(1.4 * border.value, 3), 0.5)]
    results = check_points(problem, plant, zero, points, perturbation_m=1e-5,
                           duration_s=10.0, simulator=kernel_simulator)
    assert [r["predicted_stable"] for r in results] == [True, False]
    assert [r["simulated"] for r in results] == ["stable", "unstable"]
