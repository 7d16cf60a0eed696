"""Run a pipeline: every stage in order, each skipped when its inputs did not change.

The stages and their order are :data:`wmr_opt.pipeline.registry.REGISTRY`. A stage's key
hashes only what its entry declares it reads: its settings, the content of its path keys'
files, the scenario file's tables (when it reads the scenario), the code version and the
keys of the stages it depends on. A stage whose ``OUT/<stage>/result.json`` holds the same key
is not run again; a study stage that was killed half-way resumes point by point from its
store. ``OUT/run.json`` records the resolved spec, the code version, when the run started
and how long each stage took.
"""

from __future__ import annotations

import hashlib
import json
import logging
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from wmr_opt.config import write_text_atomic
from wmr_opt.pipeline.context import StageContext, StageSkippedError
from wmr_opt.pipeline.registry import REGISTRY, stage_def
from wmr_opt.pipeline.results import StageRecord
from wmr_opt.pipeline.spec import RunSpec
from wmr_opt.report.run_layout import (
    RUN_FILE,
    read_json,
    read_result,
    stage_dir,
    write_result,
)
from wmr_opt.study.version import code_version, pipeline_version

logger = logging.getLogger(__name__)

@dataclass
class PipelineOutcome:
    """What :func:`run_pipeline` did.

    Attributes
    ----------
    out : pathlib.Path
        The output folder.
    stages : list of tuple
        (stage, ``"ran"`` | ``"cached"`` | ``"skipped"``, seconds) in order.
    seconds : float
        Wall time of this call [s].
    """

    out: Path
    stages: list[tuple[str, str, float]] = field(default_factory=list)
    seconds: float = 0.0


def _file_digest(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _scenario_digest(spec: RunSpec) -> str:
    """Hash of the scenario tables (parsed; the ``[run]`` table and comments left out)."""
    data = spec.scenario_tables()
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def stage_key(spec: RunSpec, stage: str, upstream: dict[str, str]) -> str:
    """The hash a finished stage is recorded under: of its declared inputs only.

    Parameters
    ----------
    spec : RunSpec
        The run spec.
    stage : str
        The stage.
    upstream : dict
        Keys of the stages run before (those in its ``depends_on`` are included).

    Returns
    -------
    str
        Hex SHA-256 of the settings, the content of every file its path keys name, the
        scenario file's tables (not its ``[run]`` table, which the settings already hold;
        only for a stage that reads the scenario), the code version and the keys of the
        stages it depends on.
    """
    declared = stage_def(stage)
    settings = spec.stages[stage]
    files = {k: _file_digest(v) for k, v in settings.items()
             if isinstance(v, str) and k in declared.path_keys and Path(v).is_file()}
    text = json.dumps({"stage": stage, "settings": settings, "files": files,
                       "scenario": _scenario_digest(spec) if declared.reads_scenario else None,
                       "code": code_version(), "pipeline": pipeline_version(),
                       "upstream": {d: upstream.get(d) for d in declared.depends_on}},
                      sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def stage_keys(spec: RunSpec) -> dict[str, str]:
    """Every stage's key, in order (each from its dependencies' keys).

    Parameters
    ----------
    spec : RunSpec
        The run spec.

    Returns
    -------
    dict
        Stage name -> :func:`stage_key`.
    """
    keys: dict[str, str] = {}
    for stage in REGISTRY:
        keys[stage.name] = stage_key(spec, stage.name, keys)
    return keys


def _run_stage(ctx: StageContext, key: str) -> StageRecord:
    """Run one stage and record it in ``OUT/<stage>/result.json``."""
    ctx.folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    status = "ran"
    try:
        data = stage_def(ctx.stage).run_function()(ctx)
    except StageSkippedError as why:
        status, data = "skipped", {"skipped": str(why)}
        ctx.say(f"skipped: {why}")
    record = StageRecord(ctx.stage, key, status, time.perf_counter() - t0,
                         datetime.now(UTC).isoformat(timespec="seconds"), data)
    write_result(ctx.out, ctx.stage, record.as_dict())
    return record


def run_pipeline(spec: RunSpec, out: str | Path, *, fresh: bool = False,
                 workers: int | None = None, show_progress: bool = True,
                 only: tuple[str, ...] = (),
                 echo: Callable[[str], None] = logger.info, scheduler: str | None = None,
                 dask_local: int | None = None) -> PipelineOutcome:
    """Run (or resume) every stage of ``spec`` into ``out``.

    Parameters
    ----------
    spec : RunSpec
        The resolved run spec.
    out : path
        Output folder (created).
    fresh : bool
        Delete every stage's folder first and compute everything again.
    workers : int, optional
        Worker processes for the studies (default: one per core; 0: in this process).
    show_progress : bool
        Draw progress bars.
    only : tuple of str
        Run only these stages (and use the recorded data of the others); empty: all.
    echo : callable
        Prints one line of progress.
    scheduler : str, optional
        A Dask scheduler (``tcp://HOST:PORT``) for the study stages.
    dask_local : int, optional
        A local Dask cluster of this many workers on 127.0.0.1 for the study stages.

    Returns
    -------
    PipelineOutcome
    """
    t0 = time.perf_counter()
    out = Path(out)
    if fresh:
        for stage in (s.name for s in REGISTRY):
            shutil.rmtree(stage_dir(out, stage), ignore_errors=True)
    out.mkdir(parents=True, exist_ok=True)
    previous = read_json(out / RUN_FILE) or {}
    run_record = {"spec": spec.resolved(), "code_version": code_version(),
                  "started_utc": datetime.now(UTC).isoformat(timespec="seconds"),
                  "first_started_utc": previous.get("first_started_utc")
                  or datetime.now(UTC).isoformat(timespec="seconds"), "stages": {}}
    outcome = PipelineOutcome(out)
    keys: dict[str, str] = {}
    results: dict[str, dict[str, Any]] = {}
    for i, stage in enumerate((s.name for s in REGISTRY), 1):
        key = stage_key(spec, stage, keys)
        keys[stage] = key
        found = read_result(out, stage)
        done = StageRecord.from_dict(found) if found is not None else None
        if (done is not None and done.key == key) or (only and stage not in only):
            status = "cached" if done is not None and done.key == key else "not run"
            results[stage] = done.data if done is not None else {}
            seconds = done.seconds if done is not None else 0.0
            echo(f"[{i}/{len(REGISTRY)}] {stage}: {status}")
        else:
            echo(f"[{i}/{len(REGISTRY)}] {stage} ...")
            ctx = StageContext(spec, stage, spec.stages[stage], out, stage_dir(out, stage),
                               dict(results), workers, show_progress, echo, scheduler,
                               dask_local)
            record = _run_stage(ctx, key)
            status, results[stage], seconds = record.status, record.data, record.seconds
            echo(f"[{i}/{len(REGISTRY)}] {stage}: {status} in {seconds:.1f} s")
        outcome.stages.append((stage, status, seconds))
        run_record["stages"][stage] = {"status": status, "seconds": seconds}
    outcome.seconds = time.perf_counter() - t0
    run_record["seconds"] = outcome.seconds
    # Only the stages computed by this call: a cached stage's time is that of the run
    # that computed it, recorded apart.
    run_record["compute_seconds"] = sum(s for _, st, s in outcome.stages if st == "ran")
    run_record["cached_seconds"] = sum(s for _, st, s in outcome.stages if st == "cached")
    write_text_atomic(out / RUN_FILE, json.dumps(run_record, indent=1))
    return outcome
