"""Fixtures of the loop-analysis tests: the paper's gains with a boundary layer."""

from __future__ import annotations

import numpy as np
import pytest

from wmr_opt.analysis.motion import LoopTiming, SteadyMotion
from wmr_opt.analysis.problem import LoopProblem
from wmr_opt.control.smc import SMCConfig
from wmr_opt.model.params import PlantBatch, RobotParams, UncertaintyBox

#: The paper's circle: 0.1 m/s on a 0.5 m radius.
PAPER_MOTION = SteadyMotion(0.1, 2.0)
#: The paper's constant disturbance [N m].
PAPER_D = np.array([0.3, 0.3])


def paper_problem(period_s: float, latency_s: float, predict: bool = False,
                  layer: tuple[float, float] = (0.1, 0.3), box: UncertaintyBox | None = None,
                  own_plant: bool = True) -> LoopProblem:
    """The paper's gains, nominal robot; checked at the robot itself unless ``own_plant``."""
    nominal = RobotParams()
    controller = SMCConfig(gamma=(5.0, 5.0), rho=7.5, eta=(7.5, 7.5), boundary_layer=layer)
    plants = PlantBatch.single(nominal, tuple(PAPER_D)) if own_plant else None
    return LoopProblem(controller, nominal, box or UncertaintyBox(), PAPER_MOTION,
                       LoopTiming(period_s, latency_s, predict), plants)


@pytest.fixture()
def nominal() -> RobotParams:
    return RobotParams()


@pytest.fixture(name="paper_problem")
def paper_problem_fixture():
    """The factory :func:`paper_problem`."""
    return paper_problem


@pytest.fixture()
def paper_d() -> np.ndarray:
    return PAPER_D.copy()


@pytest.fixture()
def paper_motion() -> SteadyMotion:
    return PAPER_MOTION
