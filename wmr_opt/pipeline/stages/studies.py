"""The study stages, each an ordinary study run into ``OUT/<stage>/study``.

They are the gain sweep, Monte Carlo, the worst-case search, the camera-loop sweep and
the tuning.

The stage's table names a study spec file (``study = "gain_sweep.toml"``); the pipeline
writes a copy as ``OUT/<stage>/spec.toml`` with the run's scenario and the stage's
dotted overrides, so the same study can be re-run or extended with ``wmr-opt study run``.
The study resumes point by point, so a killed stage loses no finished point.
"""

from __future__ import annotations

import copy
import logging
from pathlib import Path
from typing import Any

import numpy as np

from wmr_opt.config import dump_toml, load_toml, write_text_atomic
from wmr_opt.errors import ConfigError, StudyError
from wmr_opt.pipeline.context import StageContext
from wmr_opt.pipeline.stages.camera_border import predicted_border
from wmr_opt.pipeline.stages.envelope import error_envelope
from wmr_opt.report.run_figures import camera_map_figure, envelope_figure
from wmr_opt.report.study_report import write_report
from wmr_opt.study.finish import finish
from wmr_opt.study.runner import require_store, run_study
from wmr_opt.study.spec import StudySpec, load_spec
from wmr_opt.study.store import StudyStore

logger = logging.getLogger(__name__)

#: The study kind each stage expects.
KINDS = {"sweep": "sweep", "montecarlo": "montecarlo", "worstcase": "worstcase",
         "camera_sweep": "sweep", "tune": "tune"}


def _override(doc: dict[str, Any], dotted: str, value: Any, stage: str) -> None:
    """Set ``table.key`` (``scenario.table.key`` for a scenario override) in ``doc``."""
    parts = dotted.split(".", 2 if dotted.startswith("scenario.") else 1)
    if len(parts) < 2 or not all(parts):
        raise ConfigError(f"run.{stage}.{dotted}: expected 'table.key' of the study spec")
    table: dict[str, Any] = doc
    for name in parts[:-1]:
        nxt = table.setdefault(name, {})
        if not isinstance(nxt, dict):
            raise ConfigError(f"run.{stage}.{dotted}: {name} is not a table of the study spec")
        table = nxt
    table[parts[-1]] = copy.deepcopy(value)


def study_document(ctx: StageContext) -> dict[str, Any]:
    """The stage's study spec: the named file, the run's scenario, the overrides.

    Parameters
    ----------
    ctx : StageContext
        The stage.

    Returns
    -------
    dict
        The study spec document (as TOML would parse it).
    """
    source = Path(ctx.settings["study"])
    doc = load_toml(source, f"study spec of run.{ctx.stage}")
    study = doc.setdefault("study", {})
    if study.get("kind") != KINDS[ctx.stage]:
        raise ConfigError(f"run.{ctx.stage}.study: expected a {KINDS[ctx.stage]} study, "
                          f"{source} is {study.get('kind')!r}")
    study["scenario"] = str(ctx.spec.scenario_file)
    study.setdefault("name", f"{ctx.spec.name}-{ctx.stage}")
    for key, value in ctx.settings.items():
        if "." in key:
            _override(doc, key, value, ctx.stage)
    return doc


def _envelope(ctx: StageContext, spec: StudySpec, store: StudyStore,
              analysis: dict[str, Any]) -> dict[str, Any]:
    """The Monte Carlo error over time: envelope data (npz) and its figure."""
    ctx.say(f"error envelope over time of {ctx.settings['envelope_samples']} samples ...")
    env = error_envelope(spec.build_scenario(), store, analysis, spec.params,
                         ctx.settings["envelope_samples"])
    npz = ctx.folder / "envelope.npz"
    np.savez_compressed(npz, t_s=env["t_s"], **{f"q_{k}": v for k, v in
                                                 env["quantiles"].items()})
    fig = envelope_figure(env["t_s"], env["quantiles"], env["curves"], env["samples"],
                          ctx.folder)
    late = env["t_s"] >= spec.build_scenario().simulation.rms_after_s
    return {"envelope": {
        "figure": ctx.rel(fig), "data": ctx.rel(npz), "samples": env["samples"],
        "after_s": spec.build_scenario().simulation.rms_after_s,
        "max_error_after_m": {k: float(np.max(v[late])) if late.any() else None
                              for k, v in env["quantiles"].items()},
        "curves_max_error_after_m": {k: float(np.max(v[late])) if late.any() else None
                                     for k, v in env["curves"].items()}}}


def _border(ctx: StageContext, doc: dict[str, Any], spec: StudySpec,
            analysis: dict[str, Any]) -> dict[str, Any]:
    """The camera sweep's predicted stability border and the map figure."""
    sweep = doc.get("sweep", {})
    scenario = spec.build_scenario()
    rates = [float(r) for r in sweep.get("measurement.camera_rate_hz",
                                         [scenario.measurement.camera_rate_hz])]
    layers = [list(b) for b in sweep.get("boundary_layer", [])
              if all(float(x) > 0 for x in b)]
    grid = np.linspace(0.0, float(ctx.settings["border_latency_max_s"]),
                       int(ctx.settings["border_points"]))
    ctx.say(f"predicted stability border: {len(layers)} layer(s) x {len(rates)} rate(s) x "
            f"{len(grid)} latencies ...")
    borders = predicted_border(scenario, rates, layers, grid) if rates and all(rates) else []
    sw = analysis.get("sweep", {})
    fig = camera_map_figure(sw.get("points", []), sw.get("axes", {}), borders, ctx.folder)
    return {"border": borders, "map_figure": None if fig is None else ctx.rel(fig)}


def _extra(ctx: StageContext, spec: StudySpec, store: StudyStore,
           analysis: dict[str, Any]) -> dict[str, Any]:
    """What the run's page shows beyond the study's own report."""
    if ctx.stage == "montecarlo":
        return _envelope(ctx, spec, store, analysis)
    if ctx.stage == "camera_sweep":
        return _border(ctx, study_document(ctx), spec, analysis)
    return {}


def run(ctx: StageContext) -> dict[str, Any]:
    """Run the stage's study and write its summary, its own report and (tune) tuned.toml.

    Parameters
    ----------
    ctx : StageContext
        The stage.

    Returns
    -------
    dict
        ``study_dir`` and ``spec_file`` (relative to OUT), ``kind``, ``points``, and for
        tuning ``tuned`` (the verified config, or None) and ``candidate``.
    """
    doc = study_document(ctx)
    spec_file = ctx.folder / "spec.toml"
    write_text_atomic(spec_file, dump_toml(doc, header=f"Study of stage {ctx.stage} of "
                                                      f"{ctx.spec.path}"))
    try:
        spec = load_spec(spec_file)
    except ConfigError as err:  # name the run's table that made this study
        raise ConfigError(f"run.{ctx.stage} (its study {spec_file}): {err}") from None
    study_dir = ctx.folder / "study"
    outcome = run_study(spec, study_dir, workers=ctx.workers, scheduler=ctx.scheduler,
                        dask_local=ctx.dask_local, show_progress=ctx.show_progress)
    st = outcome.status
    ctx.say(f"{spec.name}: {st['done']} of {st['total']} points ({outcome.computed} computed "
            f"in {outcome.wall_seconds:.1f} s)")
    if outcome.interrupted:
        raise KeyboardInterrupt
    if outcome.failed or not outcome.complete:
        raise StudyError(f"stage {ctx.stage}: {outcome.failed} point(s) of {spec_file} "
                         f"failed; run again to retry them")
    with require_store(study_dir) as store:
        analysis = finish(study_dir, store)
        report = write_report(study_dir, analysis, store)
        extra = _extra(ctx, spec, store, analysis)
    data: dict[str, Any] = {"kind": spec.kind, "name": spec.name,
                            "spec_file": ctx.rel(spec_file), "study_dir": ctx.rel(study_dir),
                            "report": ctx.rel(report), "points": st["total"],
                            "computed": outcome.computed, "backend": outcome.backend,
                            **extra}
    if spec.kind == "tune":
        tuned = study_dir / "tuned.toml"
        data["tuned"] = ctx.rel(tuned) if tuned.is_file() else None
        data["candidate"] = ctx.rel(study_dir / "candidate.toml") \
            if (study_dir / "candidate.toml").is_file() else None
        data["verified"] = bool(analysis.get("verification", {}).get("passed"))
        copy = ctx.out / "tuned.toml"  # the run's tuned config, beside its report
        if tuned.is_file():
            write_text_atomic(copy, tuned.read_text())
        else:
            copy.unlink(missing_ok=True)  # never leave a stale verified config
        ctx.say("tuned config verified" if data["verified"] else
                "tuning found no verified config (candidate.toml only)")
    return data
