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

from wmr_opt.report.run_layout import STAGE_LAYOUTS, StageLayout

if TYPE_CHECKING:
    from wmr_opt.pipeline.context import StageContext

logger = logging.getLogger(__name__)

#: One stage key: (expected type, default - None for required -, help with unit).
KeyDecl = tuple[type | tuple[type, ...], object, str]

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
    keys : dict
        The ``[run.<stage>]`` keys: name -> (type, default or None if required, help).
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
    keys: dict[str, KeyDecl] = field(default_factory=dict)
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


_STUDY_KEY: dict[str, KeyDecl] = {
    "study": (str, None, "study spec file; dotted keys override its keys")}

_PLAN_KEYS: dict[str, KeyDecl] = {
    "map": (str, None, "map file for the planner (polygon obstacles, start, goal)"),
    "timing": (str, "optimal", '"optimal" (minimum time in the limits) or "cruise"'),
    "wheel_torque_limit_Nm": ((int, float), 20.0, "wheel-torque limit of the optimal "
                              "timing (over the scenario's box) and of the controller "
                              "in the rest-to-rest run [N m]"),
    "boundary_layer": (list, [0.005, 0.01], "controller boundary layer Phi1 [m/s], "
                       "Phi2 [rad/s] of the rest-to-rest run"),
    "grid_points": (int, 0, "nodes of the optimal timing's arc-length grid; 0: the "
                    "map's [timing] grid_points (else 500)"),
    "settle_s": ((int, float), 3.0, "simulated time of the rest-to-rest run after the "
                 "reference stops [s]"),
}

_SIMULATE_KEYS: dict[str, KeyDecl] = {
    "camera": (dict, {}, "scenario tables of the camera loop ([measurement], "
               "[estimator]), merged over the scenario's"),
}

_VISION_KEYS: dict[str, KeyDecl] = {
    "camera": (str, None, "camera constants file (sensor, pixel pitch, image size) of "
               "the camera that renders the views"),
    "f_mm": ((int, float), 7.96, "focal length of the true camera [mm] (paper Table 1)"),
    "kappa1_per_mm2": ((int, float), 0.003946, "radial distortion of the true camera "
                       "[1/mm^2] (paper Table 1)"),
    "T_mm": (list, [1.49, 2.84, 429.38], "translation (Tx, Ty, Tz) of the true camera "
             "[mm], camera = R floor + T (paper Table 1)"),
    "R_deg": (list, [5.98, 8.73, -0.02], "rotation angles (Rx, Ry, Rz) of the true "
              "camera [deg] (paper Table 1)"),
    "pixel_noise_px": ((int, float), 0.5, "std of the noise added to each coordinate of "
                       "the detected corners of the calibration view [px]"),
    "method": (str, "full", '"full" (Tsai Stage 1 linear, Stage 2 for f, Tz, kappa1, then '
               'maximum likelihood over R, T, f, kappa1) or "basic" (without the last '
               'step, as the paper)'),
    "repeats": (int, 20, "calibrations repeated with fresh pixel noise, by both methods, "
                "to check the stated uncertainty (0: none)"),
    "frames": (int, 40, "frames rendered along the nominal run to localise the robot"),
    "marker_side_mm": ((int, float), 40.0, "side of the robot's ArUco marker [mm]"),
    "marker_height_mm": ((int, float), 0.0, "height of the marker above the floor [mm]"),
    "seed": (int, 1, "seed of the pixel and grey-level noise"),
}

_DEPLOY_KEYS: dict[str, KeyDecl] = {
    "hil_duration_s": ((int, float), 5.0, "length of the hardware-in-the-loop run [s]"),
    "baud": (int, 115200, "serial rate of the emulated link [bit/s]"),
    "hil_control_period_s": ((int, float), 0.0, "control period of the HIL run [s], "
                             "whole ms; 0: the tuned config's, or the shortest the link "
                             "carries at the baud rate when that is shorter"),
    "slew_Nm_per_ms": ((int, float), 1.0, "torque slew limit written to wmr_gains.h "
                       "[N m/ms]"),
    "corrupted_frames": (int, 2, "corrupted frames sent to the board once it is "
                         "disarmed after the run, to show they are dropped and counted"),
    "tolerance_mm": ((int, float), 1.0, "largest HIL-vs-simulation position difference "
                     "the check passes [mm]"),
}

_STUDIES = "wmr_opt.pipeline.stages.studies:run"

#: What each stage declares, by name (the layout comes from STAGE_LAYOUTS).
_DECLARED: dict[str, dict[str, Any]] = {
    "plan": {"run": "wmr_opt.pipeline.stages.plan:run", "keys": _PLAN_KEYS,
             "path_keys": ("map",)},
    "simulate": {"run": "wmr_opt.pipeline.stages.simulate:run", "keys": _SIMULATE_KEYS},
    "sweep": {"run": _STUDIES, "keys": _STUDY_KEY, "path_keys": ("study",), "study": True},
    "montecarlo": {"run": _STUDIES, "path_keys": ("study",), "study": True, "keys": {
        **_STUDY_KEY,
        "envelope_samples": (int, 256, "stored samples re-simulated for the error envelope "
                             "over time")}},
    "worstcase": {"run": _STUDIES, "keys": _STUDY_KEY, "path_keys": ("study",),
                  "study": True},
    "camera_sweep": {"run": _STUDIES, "path_keys": ("study",), "study": True, "keys": {
        **_STUDY_KEY,
        "border_latency_max_s": ((int, float), 0.1, "end of the latency grid of the "
                                 "predicted stability border [s]"),
        "border_points": (int, 21, "latencies on the grid of the predicted border")}},
    "tune": {"run": _STUDIES, "keys": _STUDY_KEY, "path_keys": ("study",), "study": True},
    "vision": {"run": "wmr_opt.pipeline.stages.vision:run", "keys": _VISION_KEYS,
               "path_keys": ("camera",), "depends_on": ("simulate",),
               "reads_scenario": False},
    "deploy": {"run": "wmr_opt.pipeline.stages.deploy:run", "keys": _DEPLOY_KEYS,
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
        missing = [k for k in stage.path_keys if k not in stage.keys]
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

#: Stages that run a study spec.
STUDY_STAGES: tuple[str, ...] = tuple(s.name for s in REGISTRY if s.study)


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
