"""One analysis problem: the controller, the models, the reference motion and the timing.

:class:`LoopProblem` is what every border search varies (latency, boundary-layer scale,
gain scale); :func:`vertex_plants` lists the plants it is checked at (the corners of the
uncertainty box, disturbance signs included).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from wmr_opt.analysis.linearize import LinearLoop, linearize_loop
from wmr_opt.analysis.motion import LoopTiming, SteadyMotion
from wmr_opt.control.smc import SMCConfig
from wmr_opt.model.params import PlantBatch, RobotParams, UncertaintyBox


@dataclass(frozen=True)
class LoopProblem:
    """The loop to analyse.

    Parameters
    ----------
    controller : SMCConfig
        Gains and options of the law (its ``d_max_Nm`` from the box).
    nominal : RobotParams
        The controller's model (also the predictor's).
    box : UncertaintyBox
        The uncertainty box whose corners are checked.
    motion : SteadyMotion
        The reference's steady motion.
    timing : LoopTiming
        Update period, latency and prediction.
    plants : PlantBatch, optional
        The plants to check instead of the corners of ``box`` (e.g. the scenario's own
        plant alone); ``box`` still sets the law's ``beta_max``.
    """

    controller: SMCConfig
    nominal: RobotParams
    box: UncertaintyBox
    motion: SteadyMotion
    timing: LoopTiming
    plants: PlantBatch | None = None

    def __hash__(self) -> int:
        plants = None if self.plants is None else (self.plants.params.tobytes(),
                                                   self.plants.disturbance_Nm.tobytes())
        return hash((self.controller, self.nominal, self.box, self.motion, self.timing,
                     plants))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, LoopProblem) and hash(self) == hash(other)

    def with_plants(self, plants: PlantBatch | None) -> LoopProblem:
        """The same problem checked at ``plants`` (None: the corners of the box)."""
        return dataclasses.replace(self, plants=plants)

    @property
    def cpar(self) -> np.ndarray:
        """The law's parameter vector (CONTROLLER_PARAM_NAMES order)."""
        return self.controller.parameter_vector(self.nominal, self.box)

    def with_latency(self, latency_s: float) -> LoopProblem:
        """The same problem with latency ``latency_s`` [s]."""
        return dataclasses.replace(self, timing=dataclasses.replace(self.timing,
                                                                    latency_s=latency_s))

    def with_layer_scale(self, scale: float) -> LoopProblem:
        """The same problem with both boundary layers multiplied by ``scale``."""
        layer = tuple(scale * b for b in self.controller.boundary_layer)
        return dataclasses.replace(self, controller=dataclasses.replace(
            self.controller, boundary_layer=layer))

    def with_gain_scale(self, scale: float) -> LoopProblem:
        """The same problem with ``gamma``, ``rho`` and ``eta`` multiplied by ``scale``."""
        c = self.controller
        return dataclasses.replace(self, controller=dataclasses.replace(
            c, gamma=tuple(scale * g for g in c.gamma), rho=scale * c.rho,
            eta=tuple(scale * e for e in c.eta)))

    def linearize(self, plant: np.ndarray, disturbance_Nm: np.ndarray) -> LinearLoop:
        """The linearised loop for one plant (see :func:`linearize_loop`).

        Parameters
        ----------
        plant : numpy.ndarray
            (5,) plant parameters (SI).
        disturbance_Nm : numpy.ndarray
            (2,) constant disturbance [N m].
        """
        return linearize_loop(self.cpar, self.motion, self.timing, plant, disturbance_Nm,
                              self.nominal.as_vector(), self.controller.accel_estimate)


def vertex_plants(problem: LoopProblem) -> PlantBatch:
    """The plants checked: ``problem.plants``, else the corners of the box.

    ``UncertaintyBox.vertices`` gives 64 corners when every width and both disturbance
    bounds are non-zero.
    """
    if problem.plants is not None:
        return problem.plants
    return problem.box.vertices(problem.nominal)
