"""The scenario's ``[reference]`` table: one declaration per reference kind.

``kind`` selects the dataclass; its fields are the kind's config keys
(:func:`wmr_opt.config.key`), and its ``trajectory`` method builds the
:class:`~wmr_opt.trajectory.Trajectory` the controller tracks. Degrees appear only in keys
ending ``_deg``. A planned reference records the SHA-256 of its map file, so a resolved
scenario (and so a study's hash and point ids) changes when the map's content does.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wmr_opt.config import (
    REQUIRED,
    Table,
    check_fields,
    key,
    read_table,
    table_values,
)
from wmr_opt.errors import ConfigError
from wmr_opt.model.params import RobotParams, UncertaintyBox
from wmr_opt.planning.geometry import load_map
from wmr_opt.planning.timing import PlanTiming, read_plan_timing
from wmr_opt.trajectory import (
    CircleTrajectory,
    FigureEightTrajectory,
    LineTrajectory,
    Trajectory,
    WaypointTrajectory,
)

#: A robot's initial pose ``(x_m, y_m, phi_rad)`` [m, m, rad], or None.
StartPose = tuple[float, float, float] | None


@dataclass(frozen=True)
class CircleReference:
    """``kind = "circle"``: constant speed on a circle."""

    center_m: tuple[float, float] = key((0.3, 0.9), "vector", length=2, unit="m",
                                        help="centre of the circle")
    radius_m: float = key(0.5, "number", unit="m", minimum=0, exclusive=True, help="radius")
    speed_mps: float = key(0.1, "number", unit="m/s", minimum=0, exclusive=True,
                           help="speed along the circle")
    start_angle_deg: float = key(-90.0, "number", unit="deg",
                                 help="polar angle of the start point about the centre")
    clockwise: bool = key(False, "boolean", help="travel clockwise")

    def __post_init__(self) -> None:
        check_fields(self, "reference")

    def trajectory(self, duration_s: float, start_pose: StartPose = None) -> Trajectory:
        """The reference over ``duration_s`` [s] (``start_pose`` is not used)."""
        return CircleTrajectory(self.center_m, self.radius_m, self.speed_mps,
                                math.radians(self.start_angle_deg), duration_s, self.clockwise)


@dataclass(frozen=True)
class LineReference:
    """``kind = "line"``: constant speed along a straight line."""

    start_m: tuple[float, float] = key((0.3, 0.4), "vector", length=2, unit="m",
                                       help="start point")
    heading_deg: float = key(0.0, "number", unit="deg", help="direction of travel")
    speed_mps: float = key(0.1, "number", unit="m/s", minimum=0, exclusive=True,
                           help="speed")

    def __post_init__(self) -> None:
        check_fields(self, "reference")

    def trajectory(self, duration_s: float, start_pose: StartPose = None) -> Trajectory:
        """The reference over ``duration_s`` [s] (``start_pose`` is not used)."""
        return LineTrajectory(self.start_m, math.radians(self.heading_deg), self.speed_mps,
                              duration_s)


@dataclass(frozen=True)
class FigureEightReference:
    """``kind = "figure8"``: a lemniscate-like figure eight."""

    center_m: tuple[float, float] = key((0.0, 0.0), "vector", length=2, unit="m",
                                        help="centre of the figure")
    amplitude_m: float = key(0.5, "number", unit="m", minimum=0, exclusive=True,
                             help="half-width of the figure")
    period_s: float = key(40.0, "number", unit="s", minimum=0, exclusive=True,
                          help="time of one figure")

    def __post_init__(self) -> None:
        check_fields(self, "reference")

    def trajectory(self, duration_s: float, start_pose: StartPose = None) -> Trajectory:
        """The reference over ``duration_s`` [s] (``start_pose`` is not used)."""
        return FigureEightTrajectory(self.center_m, self.amplitude_m, self.period_s,
                                     duration_s)


@dataclass(frozen=True)
class WaypointsReference:
    """``kind = "waypoints"``: a polyline through points, rounded and timed."""

    points_m: tuple[tuple[float, float], ...] = key(
        REQUIRED, "points", unit="m", min_count=2, help="the waypoints [[x, y], ...]")
    speed_mps: float = key(0.1, "number", unit="m/s", minimum=0, exclusive=True,
                           help="cruise speed")
    max_accel_mps2: float | None = key(None, "number", unit="m/s^2", minimum=0,
                                       exclusive=True, optional=True,
                                       help="peak acceleration of the start and stop ramps; "
                                            "none: start and end at cruise speed")

    def __post_init__(self) -> None:
        check_fields(self, "reference")

    def trajectory(self, duration_s: float, start_pose: StartPose = None) -> Trajectory:
        """The reference (its own duration; ``duration_s`` and ``start_pose`` are not used)."""
        return WaypointTrajectory(np.array(self.points_m), self.speed_mps, self.max_accel_mps2)


@dataclass(frozen=True)
class PlanReference:
    """``kind = "plan"``: the planned, smoothed and timed path of a map file."""

    map: str = key(REQUIRED, "string",
                   help="map file for 'wmr-opt plan', relative to the scenario")
    speed_mps: float | None = key(None, "number", unit="m/s", minimum=0, exclusive=True,
                                  optional=True, help="cruise speed (default: the map's)")
    max_accel_mps2: float | None = key(None, "number", unit="m/s^2", minimum=0,
                                       exclusive=True, optional=True,
                                       help="peak ramp acceleration (default: the map's)")
    map_sha256: str | None = key(None, "string", optional=True,
                                 help="SHA-256 of the map file's content, written by the "
                                      "resolved scenario; a map that changed since is an "
                                      "error")
    timing: PlanTiming = field(default_factory=PlanTiming)

    def __post_init__(self) -> None:
        check_fields(self, "reference")

    def trajectory(self, duration_s: float, start_pose: StartPose = None,
                   nominal: RobotParams | None = None, box: UncertaintyBox | None = None
                   ) -> Trajectory:
        """The planned reference (its own duration; ``duration_s`` is not used).

        Parameters
        ----------
        duration_s : float
            Not used [s].
        start_pose : tuple of float, optional
            ``(x_m, y_m, phi_rad)``, the robot's initial pose (``[initial]``): the planner
            starts there, heading ``phi_rad``, instead of at the map's start point and
            start heading.
        nominal, box : RobotParams, UncertaintyBox, optional
            The plants whose wheel torques an ``"optimal"`` timing bounds (the nominal model
            and, unless ``timing.nominal``, every vertex of the box).

        Returns
        -------
        Trajectory
            The planned, smoothed and timed reference.
        """
        from wmr_opt.planning import trajectory_from_map

        path = Path(self.map)
        if not path.is_file():
            raise ConfigError(f"reference.map: no such map file {path}")
        return trajectory_from_map(path, speed_mps=self.speed_mps,
                                   max_accel_mps2=self.max_accel_mps2, start_pose=start_pose,
                                   timing=self.timing, robot=nominal, box=box)


#: Reference kinds and their declarations.
REFERENCE_KINDS: dict[str, type] = {
    "circle": CircleReference, "line": LineReference, "figure8": FigureEightReference,
    "waypoints": WaypointsReference, "plan": PlanReference,
}

AnyReference = (CircleReference | LineReference | FigureEightReference | WaypointsReference
                | PlanReference)


def read_reference(table: Table, base_dir: Path) -> AnyReference:
    """Read ``[reference]``: ``kind`` (default ``"circle"``) and that kind's keys.

    A ``plan`` reference's map path is resolved against ``base_dir``; without its own
    ``[reference.timing]`` it takes the map's ``[timing]`` (else the cruise timing).
    """
    kind = table.string("kind", "circle", tuple(REFERENCE_KINDS))
    timing = (read_plan_timing(table.table("timing"))
              if kind == "plan" and table.has("timing") else None)
    spec = read_table(REFERENCE_KINDS[kind], table)
    if timing is not None:
        spec = dataclasses.replace(spec, timing=timing)
    if isinstance(spec, PlanReference):
        path = (base_dir / spec.map).resolve()
        if not path.is_file():
            raise ConfigError(f"reference.map: no such map file {path}")
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        if spec.map_sha256 is not None and spec.map_sha256 != digest:
            raise ConfigError(f"reference.map_sha256: the map file {path} changed since the "
                              f"scenario was resolved (expected {spec.map_sha256[:12]}..., "
                              f"found {digest[:12]}...)")
        spec = dataclasses.replace(spec, map=str(path), map_sha256=digest)
        if timing is None:
            spec = dataclasses.replace(spec, timing=load_map(path).timing or PlanTiming())
    return spec


def reference_values(spec: AnyReference) -> dict[str, Any]:
    """The resolved ``[reference]`` table: ``kind`` and the kind's keys."""
    kind = next(k for k, cls in REFERENCE_KINDS.items() if isinstance(spec, cls))
    values: dict[str, Any] = {"kind": kind, **table_values(spec)}
    if isinstance(spec, PlanReference):
        values["timing"] = spec.timing.values()
    return values
