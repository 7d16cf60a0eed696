"""Exception hierarchy of wmr_opt.

Every error the toolkit raises on bad input derives from :class:`WmrOptError`, so a
caller (and the CLI) can catch one type. Messages name the offending key, polygon,
point or frame and what was expected.
"""

from __future__ import annotations


class WmrOptError(Exception):
    """Base class of every error raised by wmr_opt on bad input or an impossible request."""


class ConfigError(WmrOptError, ValueError):
    """A configuration (scenario, study spec, map, camera file) is malformed.

    The message names the key (dotted path, e.g. ``controller.gamma``) and the
    expected type or unit.
    """


class GeometryError(WmrOptError, ValueError):
    """Invalid geometry: a polygon that is not simple, a point inside an obstacle, ..."""


class NoPathError(WmrOptError):
    """The goal cannot be reached from the start in the free space."""


class CalibrationError(WmrOptError, ValueError):
    """Camera calibration cannot proceed (too few points, degenerate data, NaN, ...)."""


class SimulationError(WmrOptError):
    """The simulator was asked for something it cannot do (bad shapes, bad step sizes)."""


class LinkError(WmrOptError):
    """A serial link to the low-level controller failed or timed out."""


class StudyError(WmrOptError):
    """A study store or study run cannot proceed (foreign store, corrupt record, ...)."""


class OutputPathError(WmrOptError, OSError):
    """An output path (a report folder, a figure, a written config) cannot be written.

    The message names the path and the reason (a parent that is a regular file, a
    read-only file system, no permission).
    """
