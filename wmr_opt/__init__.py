"""wmr_opt: plan, control, verify, localise and deploy a camera-guided two-wheeled robot.

The public API, in the order of a job (the README's "Python quickstart" runs it)::

    import wmr_opt

    plan = wmr_opt.plan_path(wmr_opt.load_map("studies/maps/paper_map.toml"))
    result = wmr_opt.load_scenario("studies/paper.toml").run()
    outcome = wmr_opt.run_study(wmr_opt.load_spec("studies/quickstart_montecarlo.toml"), "out")
    summary = wmr_opt.summarize_study(outcome.out_dir)

- planning: :func:`load_map`, :func:`plan_path` -> :class:`PlanResult`
  (:class:`PlanningMap` in, a timed :class:`Trajectory` out);
- simulation: :func:`load_scenario` -> :class:`Scenario`, whose ``run()`` returns a
  :class:`BatchResult` (metrics per sample);
- studies: :func:`load_spec` -> :class:`StudySpec`, :func:`run_study` -> :class:`RunOutcome`
  (resumable, in worker processes; works from a script without an
  ``if __name__ == "__main__":`` guard), :func:`summarize_study`;
- a tuned controller: :func:`load_tuned` -> :class:`TunedConfig`;
- the whole job (``wmr-opt run``): :func:`load_run_spec` -> :class:`RunSpec`,
  :func:`run_pipeline` -> :class:`PipelineOutcome`;
- the reference trajectories (:class:`CircleTrajectory`, :class:`LineTrajectory`,
  :class:`FigureEightTrajectory`, :class:`WaypointTrajectory`, :class:`ReferenceSample`)
  and the exceptions, all under :class:`WmrOptError`.

Every name but the exceptions is imported on first use (PEP 562), so ``import wmr_opt``
loads none of CasADi, CVXPY, OpenCV or SciPy. Everything else lives in the sub-packages
(``model``, ``control``, ``planning``, ``vision``, ``sim``, ``study``, ``deploy``,
``report``, ``pipeline``, ``commands``). See ``docs/architecture.md``,
``docs/equations.md`` and ``docs/protocol.md``; ``help(wmr_opt.NAME)`` documents each name.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from wmr_opt._version import __version__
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

if TYPE_CHECKING:
    from wmr_opt.api import (
        load_map,
        load_scenario,
        load_spec,
        load_tuned,
        plan_path,
        summarize_study,
    )
    from wmr_opt.control.tuned import TunedConfig
    from wmr_opt.pipeline.runner import PipelineOutcome, run_pipeline
    from wmr_opt.pipeline.spec import RunSpec, load_run_spec
    from wmr_opt.planning.geometry import PlanningMap
    from wmr_opt.planning.pipeline import PlanResult
    from wmr_opt.sim.batch import BatchResult
    from wmr_opt.sim.scenario import Scenario
    from wmr_opt.study.runner import RunOutcome, run_study
    from wmr_opt.study.spec import StudySpec
    from wmr_opt.trajectory import (
        CircleTrajectory,
        FigureEightTrajectory,
        LineTrajectory,
        ReferenceSample,
        Trajectory,
        WaypointTrajectory,
    )

#: Public name -> the module it is imported from on first use.
_LAZY: dict[str, str] = {
    "CircleTrajectory": "wmr_opt.trajectory",
    "FigureEightTrajectory": "wmr_opt.trajectory",
    "LineTrajectory": "wmr_opt.trajectory",
    "ReferenceSample": "wmr_opt.trajectory",
    "Trajectory": "wmr_opt.trajectory",
    "WaypointTrajectory": "wmr_opt.trajectory",
    "load_map": "wmr_opt.api",
    "plan_path": "wmr_opt.api",
    "load_scenario": "wmr_opt.api",
    "load_spec": "wmr_opt.api",
    "summarize_study": "wmr_opt.api",
    "PlanningMap": "wmr_opt.planning.geometry",
    "PlanResult": "wmr_opt.planning.pipeline",
    "Scenario": "wmr_opt.sim.scenario",
    "BatchResult": "wmr_opt.sim.batch",
    "StudySpec": "wmr_opt.study.spec",
    "run_study": "wmr_opt.study.runner",
    "RunOutcome": "wmr_opt.study.runner",
    "load_tuned": "wmr_opt.api",
    "TunedConfig": "wmr_opt.control.tuned",
    "load_run_spec": "wmr_opt.pipeline.spec",
    "RunSpec": "wmr_opt.pipeline.spec",
    "run_pipeline": "wmr_opt.pipeline.runner",
    "PipelineOutcome": "wmr_opt.pipeline.runner",
}

__all__ = [
    "BatchResult",
    "CalibrationError",
    "CircleTrajectory",
    "ConfigError",
    "FigureEightTrajectory",
    "GeometryError",
    "LineTrajectory",
    "LinkError",
    "NoPathError",
    "PipelineOutcome",
    "PlanResult",
    "PlanningMap",
    "ReferenceSample",
    "RunOutcome",
    "RunSpec",
    "Scenario",
    "SimulationError",
    "StudyError",
    "StudySpec",
    "Trajectory",
    "TunedConfig",
    "WaypointTrajectory",
    "WmrOptError",
    "__version__",
    "load_map",
    "load_run_spec",
    "load_scenario",
    "load_spec",
    "load_tuned",
    "plan_path",
    "run_pipeline",
    "run_study",
    "summarize_study",
]


def __getattr__(name: str) -> Any:
    """Import a public name's module on first use (PEP 562) and keep the name here."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'wmr_opt' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The module's names, the lazily imported ones included."""
    return sorted(set(globals()) | set(__all__))
