"""wmr_opt: plan, control, verify, localise and deploy a camera-guided two-wheeled robot.

The public names most users need (the exceptions and the reference trajectories) are
re-exported here; everything else lives in the sub-packages (``model``, ``control``,
``planning``, ``vision``, ``sim``, ``study``, ``deploy``, ``report``, ``commands``). See
``docs/architecture.md``, ``docs/equations.md`` and ``docs/protocol.md``.
"""

from __future__ import annotations

from wmr_opt.errors import (
    CalibrationError,
    ConfigError,
    GeometryError,
    LinkError,
    NoPathError,
    SimulationError,
    StudyError,
    WmrOptError,
)
from wmr_opt.trajectory import (
    CircleTrajectory,
    FigureEightTrajectory,
    LineTrajectory,
    ReferenceSample,
    Trajectory,
    WaypointTrajectory,
)

__version__ = "0.1.0"

__all__ = [
    "CalibrationError",
    "CircleTrajectory",
    "ConfigError",
    "FigureEightTrajectory",
    "GeometryError",
    "LineTrajectory",
    "LinkError",
    "NoPathError",
    "ReferenceSample",
    "SimulationError",
    "StudyError",
    "Trajectory",
    "WaypointTrajectory",
    "WmrOptError",
    "__version__",
]
