"""The pipeline's stages, each declared once: keys, inputs, run function and report section.

A :class:`StageDef` extends the report's :class:`~wmr_opt.report.run_layout.StageLayout`
(name, title, section, template: the part the report, a lower layer, needs) with what the
pipeline needs: the ``[run.<stage>]`` keys the stage takes, which of them are files, the
earlier stages whose data it reads, whether it reads the scenario, and its ``run``
function. The spec reader (:mod:`wmr_opt.pipeline.spec`), the runner (order, cache key,
the inputs a stage may read), ``wmr-opt run --only`` and the docs' key table all read
:data:`REGISTRY`; nothing else lists the stages.

Adding a stage: its module under ``stages/`` with a ``run(ctx)``, one entry here, one row
of :data:`~wmr_opt.report.run_layout.STAGE_LAYOUTS`, and its report section (builder,
template) unless an existing section shows it.
"""

from __future__ import annotations

import importlib
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from wmr_opt.config import REQUIRED, key, key_fields
from wmr_opt.report.run_layout import STAGE_LAYOUTS, StageLayout
from wmr_opt.vision.stage_keys import VisionStageKeys

if TYPE_CHECKING:
    from wmr_opt.pipeline.context import StageContext

logger = logging.getLogger(__name__)

#: The input name a stage declares to read the run's scenario file.
SCENARIO = "scenario"


@dataclass(frozen=True)
class StageDef:
    """One pipeline stage.

    Attributes
    ----------
    layout : StageLayout
        Name, title and report section (:data:`~wmr_opt.report.run_layout.STAGE_LAYOUTS`).
    run : str
        ``"module:function"`` of the function computing the stage from a
        :class:`~wmr_opt.pipeline.context.StageContext` (imported when the stage runs).
    keys : type
        The dataclass whose fields (:func:`wmr_opt.config.key`) are the ``[run.<stage>]``
        keys: type, unit, default and help, read by :func:`~wmr_opt.config.read_table`
        and documented by :func:`~wmr_opt.config.key_rows`.
    tables : dict
        Keys that are whole sub-tables, passed on as read (name -> help).
    path_keys : tuple of str
        Keys that are file paths (resolved against the spec file; their content is part
        of the stage's cache key).
    depends_on : tuple of str
        Earlier stages whose data the stage reads (``ctx.results``; their cache keys are
        part of its key). Reading another stage's data is an error.
    reads_scenario : bool
        The stage reads the scenario file (``ctx.spec``; its tables are part of the key).
    study : bool
        The stage runs a study spec (dotted keys override the spec's keys).
    """

    layout: StageLayout
    run: str
    keys: type
    tables: dict[str, str] = field(default_factory=dict)
    path_keys: tuple[str, ...] = ()
    depends_on: tuple[str, ...] = ()
    reads_scenario: bool = True
    study: bool = False

    @property
    def name(self) -> str:
        """The stage's name."""
        return self.layout.name

    @property
    def inputs(self) -> tuple[str, ...]:
        """Everything the stage may read besides its settings: stages, and the scenario."""
        return self.depends_on + ((SCENARIO,) if self.reads_scenario else ())

    def run_function(self) -> Callable[[StageContext], dict[str, Any]]:
        """The stage's ``run`` function (its module imported now)."""
        module, _, name = self.run.partition(":")
        return getattr(importlib.import_module(module), name)


@dataclass(frozen=True)
class StudySettings:
    """``[run.<study stage>]``: the study spec (dotted keys override its keys)."""

    study: str = key(REQUIRED, "string", help="study spec file; dotted keys override its keys")


@dataclass(frozen=True)
class MonteCarloSettings(StudySettings):
    """``[run.montecarlo]``."""

    envelope_samples: int = key(256, "integer",
                                help="stored samples re-simulated for the error envelope "
                                     "over time")


@dataclass(frozen=True)
class CameraSweepSettings(StudySettings):
    """``[run.camera_sweep]``."""

    border_latency_max_s: float = key(0.1, "number", unit="s",
                                      help="end of the latency grid of the predicted "
                                           "stability border")
    border_points: int = key(21, "integer",
                             help="latencies on the grid of the predicted border")


@dataclass(frozen=True)
class PlanSettings:
    """``[run.plan]``."""

    map: str = key(REQUIRED, "string",
                   help="map file for the planner (polygon obstacles, start, goal)")
    timing: str = key("optimal", "string",
                      help='"optimal" (minimum time in the limits) or "cruise"')
    wheel_torque_limit_Nm: float = key(20.0, "number", unit="N m",
                                       help="wheel-torque limit of the optimal timing (over "
                                            "the scenario's box) and of the controller in "
                                            "the rest-to-rest run")
    boundary_layer: tuple[float, float] = key((0.005, 0.01), "vector", length=2,
                                              unit="m/s, rad/s",
                                              help="controller boundary layer Phi1, Phi2 of "
                                                   "the rest-to-rest run")
    grid_points: int = key(0, "integer",
                           help="nodes of the optimal timing's arc-length grid; 0: the "
                                "map's [timing] grid_points (else 500)")
    settle_s: float = key(3.0, "number", unit="s",
                          help="simulated time of the rest-to-rest run after the reference "
                               "stops")


@dataclass(frozen=True)
class SimulateSettings:
    """``[run.simulate]``: its only key is the ``camera`` table (:attr:`StageDef.tables`)."""


@dataclass(frozen=True)
class DeploySettings:
    """``[run.deploy]`` (ranges checked by the deploy stage)."""

    hil_duration_s: float = key(5.0, "number", unit="s",
                                help="length of the hardware-in-the-loop run")
    baud: int = key(115200, "integer", unit="bit/s", help="serial rate of the emulated link")
    hil_control_period_s: float = key(0.0, "number", unit="s",
                                      help="control period of the HIL run, whole ms; 0: the "
                                           "tuned config's, or the shortest the link carries "
                                           "at the baud rate when that is shorter")
    slew_Nm_per_ms: float = key(1.0, "number", unit="N m/ms",
                                help="torque slew limit written to wmr_gains.h")
    corrupted_frames: int = key(2, "integer",
                                help="corrupted frames sent to the board once it is disarmed "
                                     "after the run, to show they are dropped and counted")
    tolerance_mm: float = key(1.0, "number", unit="mm",
                              help="largest HIL-vs-simulation position difference the check "
                                   "passes")


#: Sub-tables a stage takes whole (checked by the stage): name -> help.
_SIMULATE_TABLES = {"camera": "scenario tables of the camera loop ([measurement], "
                              "[estimator]), merged over the scenario's"}

_STUDIES = "wmr_opt.pipeline.stages.studies:run"

#: What each stage declares, by name (the layout comes from STAGE_LAYOUTS).
_DECLARED: dict[str, dict[str, Any]] = {
    "plan": {"run": "wmr_opt.pipeline.stages.plan:run", "keys": PlanSettings,
             "path_keys": ("map",)},
    "simulate": {"run": "wmr_opt.pipeline.stages.simulate:run", "keys": SimulateSettings,
                 "tables": _SIMULATE_TABLES},
    "sweep": {"run": _STUDIES, "keys": StudySettings, "path_keys": ("study",),
              "study": True},
    "montecarlo": {"run": _STUDIES, "keys": MonteCarloSettings, "path_keys": ("study",),
                   "study": True},
    "worstcase": {"run": _STUDIES, "keys": StudySettings, "path_keys": ("study",),
                  "study": True},
    "camera_sweep": {"run": _STUDIES, "keys": CameraSweepSettings, "path_keys": ("study",),
                     "study": True},
    "tune": {"run": _STUDIES, "keys": StudySettings, "path_keys": ("study",), "study": True},
    "vision": {"run": "wmr_opt.pipeline.stages.vision:run", "keys": VisionStageKeys,
               "path_keys": ("camera",), "depends_on": ("simulate",),
               "reads_scenario": False},
    "deploy": {"run": "wmr_opt.pipeline.stages.deploy:run", "keys": DeploySettings,
               "depends_on": ("tune",)},
}


def check_registry(stages: tuple[StageDef, ...]) -> None:
    """Raise ValueError unless names are unique and every stage depends on earlier ones.

    Parameters
    ----------
    stages : tuple of StageDef
        In the order they run.
    """
    seen: set[str] = set()
    for stage in stages:
        if stage.name in seen:
            raise ValueError(f"stage {stage.name!r} is declared twice")
        later = [d for d in stage.depends_on if d not in seen]
        if later:
            raise ValueError(f"stage {stage.name!r} depends on {', '.join(later)}, which "
                             f"do not run before it")
        names = {name for name, _spec, _default, _req in key_fields(stage.keys)}
        missing = [k for k in stage.path_keys if k not in names]
        if missing:
            raise ValueError(f"stage {stage.name!r}: path keys {missing} are not its keys")
        seen.add(stage.name)


#: Every stage, in the order they run (dependencies first).
REGISTRY: tuple[StageDef, ...] = tuple(StageDef(layout, **_DECLARED[layout.name])
                                       for layout in STAGE_LAYOUTS)
check_registry(REGISTRY)

#: The stages by name.
STAGE_DEFS: dict[str, StageDef] = {s.name: s for s in REGISTRY}

#: The stage names, in order (``wmr-opt run --only`` choices).
STAGE_NAMES: tuple[str, ...] = tuple(STAGE_DEFS)


def stage_def(name: str) -> StageDef:
    """The declaration of stage ``name``.

    Raises
    ------
    ValueError
        For a name that is not a stage.
    """
    try:
        return STAGE_DEFS[name]
    except KeyError:
        raise ValueError(f"unknown stage {name!r}; expected one of "
                         f"{', '.join(STAGE_NAMES)}") from None
