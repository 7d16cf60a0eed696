"""Robot model: parameters (:mod:`.params`) and dynamics (:mod:`.dynamics`)."""

from wmr_opt.model.params import PlantBatch, RobotParams, UncertaintyBox

__all__ = ["PlantBatch", "RobotParams", "UncertaintyBox"]
