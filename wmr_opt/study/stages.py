"""The stages of each study kind: one table of stage -> planner and evaluator.

A study is a sequence of stages (:data:`KIND_STAGES`); each :class:`Stage` plans its points
from the spec and the stored results of the stages before it (so a re-run plans exactly
the same points, with the same ids, and computes only those not done) and evaluates a
task of its points in a worker (:func:`run_task`). A point's id hashes the spec, the code
version, its stage and its parameters; its random seed derives from the id.

A *task* is a plain dict (picklable, JSON-able): the resolved scenario, the study's
criteria and kind parameters, and a list of points of one stage.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from wmr_opt.sim.metrics import LOWER_BOUND_METRICS
from wmr_opt.sim.scenario import Scenario, scenario_from_dict
from wmr_opt.study import axes, certify, montecarlo, sweep
from wmr_opt.study.evaluate import evaluate_montecarlo, evaluate_on_vertices, evaluate_region
from wmr_opt.study.spec import StudySpec
from wmr_opt.study.store import StudyStore
from wmr_opt.study.tune import best_grid_point, refine_point
from wmr_opt.study.worstcase import search_point, x_from_sample

#: Samples simulated per point, used to size tasks.
_SAMPLES_PER_TASK = 1024

Points = list[dict[str, Any]]


def point_id(spec_hash: str, code_version: str, stage: str, params: dict[str, Any]) -> str:
    """Hash of everything that decides a point's result."""
    text = json.dumps({"spec": spec_hash, "code": code_version, "stage": stage,
                       "params": params}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _chunks(total: int, batch: int, gains: dict[str, Any] | None = None) -> list[dict]:
    out, k = [], 0
    while k * batch < total:
        size = min(batch, total - k * batch)
        p: dict[str, Any] = {"chunk": k, "size": size}
        if gains is not None:
            p["gains"] = gains
        out.append(p)
        k += 1
    return out


def done_results(store: StudyStore, stage: str) -> Points:
    """The finished points of ``stage``: ``id``, ``params`` and ``result`` each."""
    return [{"id": r.id, "params": r.params, "result": r.result}
            for r in store.points(stage=stage) if r.status == "done"]


def _worst_index(metric: str, values: list[float]) -> int:
    vals = [(-v if metric in LOWER_BOUND_METRICS else v) for v in values]
    vals = [(-math.inf if (v is None or math.isnan(v)) else v) for v in vals]
    return max(range(len(vals)), key=lambda i: vals[i])


def _plan_grid(spec: StudySpec, store: StudyStore) -> Points:
    return sweep.grid_points(spec.params, spec.conditions)


def _plan_vertices(spec: StudySpec, store: StudyStore) -> Points:
    return [{"gains": {}}]


def _plan_mc(spec: StudySpec, store: StudyStore) -> Points:
    """The chunks of the samples; a certification stopped early keeps those it ran."""
    chunks = _chunks(spec.params["samples"], spec.params["batch"])
    if certify.target_of(spec.kind, spec.params) is None:
        return chunks
    return certify.kept_chunks(chunks, store)


def _plan_region(spec: StudySpec, store: StudyStore) -> Points:
    p = spec.params
    return [{"offset_m": off, "torque_limit_Nm": lim, "directions": p["directions"]}
            for lim in p["torque_limits_Nm"] for off in p["offsets_m"]]


def _plan_search(spec: StudySpec, store: StudyStore) -> Points:
    """One search started from the worst vertex and the worst Monte Carlo sample."""
    p = spec.params
    metric = p["metric"]
    vert = done_results(store, "vertices")[0]["result"]
    j = _worst_index(metric, vert["metrics"][metric])
    starts = [x_from_sample(vert["vertices"]["params"][j],
                            vert["vertices"]["disturbance_Nm"][j])]
    mc = [r["result"] for r in done_results(store, "mc")]
    if mc:
        m = montecarlo.concat_metrics(mc)
        s = montecarlo.concat_samples(mc)
        j = _worst_index(metric, list(m[metric]))
        starts.append(x_from_sample(list(s["params"][j]), list(s["disturbance_Nm"][j])))
    return [{"metric": metric, "maxiter": p["maxiter"], "popsize": p["popsize"],
             "starts": starts, "gains": {}}]


def _plan_refine(spec: StudySpec, store: StudyStore) -> Points:
    return [{"start": best_grid_point(done_results(store, "grid"), spec.params)["params"]}]


def _refined_gains(store: StudyStore) -> dict[str, Any]:
    return done_results(store, "refine")[0]["result"]["best"]


def _plan_verify_vertices(spec: StudySpec, store: StudyStore) -> Points:
    return [{"gains": _refined_gains(store)}]


def _plan_verify_mc(spec: StudySpec, store: StudyStore) -> Points:
    n = spec.params["verify_samples"]
    return _chunks(n, 256, _refined_gains(store)) if n else []


def _eval_vertices(with_vertices: bool) -> Callable[..., Points]:
    def evaluate(scenario: Scenario, points: Points, criteria: dict[str, float],
                 kind_params: dict[str, Any]) -> Points:
        gains = [sweep.gains_of(p["params"].get("gains", p["params"])) for p in points]
        return evaluate_on_vertices(scenario, gains, criteria, with_vertices=with_vertices)
    return evaluate


def _eval_region(scenario: Scenario, points: Points, criteria: dict[str, float],
                 kind_params: dict[str, Any]) -> Points:
    return evaluate_region(scenario, points, criteria)


def _each(fn: Callable[..., dict[str, Any]]) -> Callable[..., Points]:
    """An evaluator that handles the points of a task one at a time."""
    def evaluate(scenario: Scenario, points: Points, criteria: dict[str, float],
                 kind_params: dict[str, Any]) -> Points:
        return [fn(scenario, p, criteria, kind_params) for p in points]
    return evaluate


@dataclass(frozen=True)
class Stage:
    """One stage of a study.

    Attributes
    ----------
    name : str
        The stage's name (stored with each point).
    plan : callable
        ``plan(spec, store) -> list of point parameters`` (earlier stages complete).
    evaluate : callable
        ``evaluate(scenario, points, criteria, kind_params) -> list of results``, run in
        a worker.
    samples_per_point : callable
        Simulations one point costs, from the kind parameters (sizes the tasks); 0 means
        one point per task.
    """

    name: str
    plan: Callable[[StudySpec, StudyStore], Points]
    evaluate: Callable[..., Points]
    samples_per_point: Callable[[dict[str, Any]], int]


def _fixed(n: int) -> Callable[[dict[str, Any]], int]:
    return lambda params: n


#: Every stage, by name.
STAGES: dict[str, Stage] = {s.name: s for s in (
    Stage("grid", _plan_grid, _eval_vertices(False), _fixed(64)),
    Stage("vertices", _plan_vertices, _eval_vertices(True), _fixed(64)),
    Stage("mc", _plan_mc, evaluate_montecarlo, lambda p: p.get("batch", 256)),
    Stage("region", _plan_region, _eval_region, lambda p: p.get("directions", 8)),
    Stage("search", _plan_search, _each(search_point), _fixed(0)),
    Stage("refine", _plan_refine, _each(refine_point), _fixed(0)),
    Stage("verify_vertices", _plan_verify_vertices, _eval_vertices(False), _fixed(64)),
    Stage("verify_mc", _plan_verify_mc, evaluate_montecarlo, lambda p: p.get("batch", 256)),
)}

#: The stages of each study kind, in order.
KIND_STAGES: dict[str, tuple[str, ...]] = {
    "sweep": ("grid",),
    "montecarlo": ("vertices", "mc"),
    "worstcase": ("vertices", "mc", "search"),
    "region": ("region",),
    "tune": ("grid", "refine", "verify_vertices", "verify_mc"),
}


def study_status(kind: str, store: StudyStore) -> dict[str, Any]:
    """Point counts and the state of every stage of the kind, reached or not.

    A stage's points are known only once the stages before it are complete, so a stage
    not yet reached has no points in the store: it is listed in ``stages_not_reached``
    and the study is not ``complete``.

    Returns
    -------
    dict
        ``total``, ``done``, ``failed``, ``pending`` (registered points), ``stages``
        (stage -> ``"done"``, ``"running"`` or ``"not reached"``), ``stages_not_reached``
        and ``complete``.
    """
    out: dict[str, Any] = dict(store.status())
    counts = store.stage_counts()
    stages: dict[str, str] = {}
    for name in KIND_STAGES[kind]:
        c = counts.get(name)
        if c is None:
            stages[name] = "not reached"
        elif c.get("pending", 0) or c.get("failed", 0):
            stages[name] = "running"
        else:
            stages[name] = "done"
    out["stages"] = stages
    out["stages_not_reached"] = [k for k, v in stages.items() if v == "not reached"]
    out["complete"] = all(v == "done" for v in stages.values())
    return out


def plan_stage(spec: StudySpec, stage: str, store: StudyStore) -> Points:
    """Parameters of the points of ``stage`` (earlier stages must be complete)."""
    return STAGES[stage].plan(spec, store)


def kind_params_for_stage(spec: StudySpec, stage: str) -> dict[str, Any]:
    """The kind parameters a worker needs (tune's verification draws no sinusoid)."""
    kp = dict(spec.params)
    if stage == "verify_mc":
        kp.setdefault("sinusoid_amplitude_Nm", [0.0, 0.0])
        kp.setdefault("sinusoid_frequency_hz", 0.0)
    return kp


def points_per_task(spec: StudySpec, stage: str, n_points: int, workers: int) -> int:
    """How many points one task evaluates together (vectorised)."""
    if spec.points_per_task:
        return spec.points_per_task
    per_point = STAGES[stage].samples_per_point(spec.params)
    if per_point == 0:
        return 1
    by_size = max(1, _SAMPLES_PER_TASK // max(1, per_point))
    by_balance = max(1, math.ceil(n_points / max(1, 2 * workers)))
    return max(1, min(by_size, by_balance))


@functools.lru_cache(maxsize=8)
def _scenario_from_text(text: str) -> Scenario:
    """A scenario from its canonical JSON, built once per worker (a plan may be slow)."""
    return scenario_from_dict(json.loads(text))


def point_scenario(resolved: dict[str, Any], override: dict[str, Any] | None) -> Scenario:
    """The scenario of a point: the study's, with its condition's tables.

    A condition's scenario is built once per worker (a few kept); the study's own is
    built afresh for every task, as without conditions (so a worker handed a resolved
    scenario whose map file changed refuses it).
    """
    if not override:
        return scenario_from_dict(resolved)
    data = axes.condition_scenario(resolved, override)
    return _scenario_from_text(json.dumps(data, sort_keys=True, separators=(",", ":")))


def _evaluate_grouped(task: dict[str, Any]) -> Points:
    """Evaluate the task's points, those of one scenario condition together, in order."""
    points = task["points"]
    groups: dict[str, list[int]] = {}
    for j, p in enumerate(points):
        groups.setdefault(axes.condition_key(p["params"].get("scenario")), []).append(j)
    results: list[Any] = [None] * len(points)
    for members in groups.values():
        scenario = point_scenario(task["scenario"],
                                  points[members[0]]["params"].get("scenario"))
        out = STAGES[task["stage"]].evaluate(scenario, [points[j] for j in members],
                                             task["criteria"], task["kind_params"])
        for j, r in zip(members, out, strict=True):
            cond = points[j]["params"].get("conditions")
            results[j] = r if cond is None else {**r, "conditions": cond}
    return results


def run_task(task: dict[str, Any]) -> list[dict[str, Any]]:
    """Evaluate a task's points; one outcome dict per point (``ok``, ``result`` or ``error``).

    Points with a scenario condition (``params["scenario"]``) are simulated in the
    study's scenario with that condition's tables. An exception fails every point of the
    task (recorded, retried on the next run); a diverged simulation is a result, not an
    error.
    """
    start = time.perf_counter()
    points = task["points"]
    try:
        results = _evaluate_grouped(task)
    except Exception as err:  # noqa: BLE001 - recorded in the store and retried
        text = f"{type(err).__name__}: {err}\n{traceback.format_exc(limit=8)}"
        return [{"id": p["id"], "ok": False, "error": text} for p in points]
    elapsed = (time.perf_counter() - start) / max(1, len(points))
    return [{"id": p["id"], "ok": True, "result": r, "elapsed_s": elapsed}
            for p, r in zip(points, results, strict=True)]
