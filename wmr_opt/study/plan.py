"""Stages of each study kind, their points, and the analysis of finished stores.

A study is a sequence of stages; the points of a stage are planned from the spec and the
stored results of the stages before it, so a re-run plans exactly the same points (same
ids) and computes only those not done. A point's id hashes the spec, the code version,
its stage and its parameters; its random seed derives from the id.
"""

from __future__ import annotations

import hashlib
import json
import math
from typing import Any

from wmr_opt.study import montecarlo, sweep
from wmr_opt.study.spec import LOWER_BOUND_METRICS, StudySpec
from wmr_opt.study.store import StudyStore
from wmr_opt.study.tune import best_grid_point, objective_value
from wmr_opt.study.worstcase import x_from_sample

STAGES = {
    "sweep": ("grid",),
    "montecarlo": ("vertices", "mc"),
    "worstcase": ("vertices", "mc", "search"),
    "region": ("region",),
    "tune": ("grid", "refine", "verify_vertices", "verify_mc"),
}
#: Samples simulated per point, used to size tasks.
_SAMPLES_PER_TASK = 1024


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


def _done_results(store: StudyStore, stage: str) -> list[dict[str, Any]]:
    return [{"id": r.id, "params": r.params, "result": r.result}
            for r in store.points(stage=stage) if r.status == "done"]


def _worst_index(metric: str, values: list[float]) -> int:
    vals = [(-v if metric in LOWER_BOUND_METRICS else v) for v in values]
    vals = [(-math.inf if (v is None or math.isnan(v)) else v) for v in vals]
    return max(range(len(vals)), key=lambda i: vals[i])


def plan_stage(spec: StudySpec, stage: str, store: StudyStore) -> list[dict[str, Any]]:
    """Parameters of the points of ``stage`` (earlier stages must be complete)."""
    p = spec.params
    if stage == "grid":
        return sweep.grid_points(p)
    if stage == "vertices":
        return [{"gains": {}}]
    if stage == "mc":
        return _chunks(p["samples"], p["batch"])
    if stage == "region":
        return [{"offset_m": off, "torque_limit_Nm": lim, "directions": p["directions"]}
                for lim in p["torque_limits_Nm"] for off in p["offsets_m"]]
    if stage == "search":
        metric = p["metric"]
        starts = []
        vert = _done_results(store, "vertices")[0]["result"]
        j = _worst_index(metric, vert["metrics"][metric])
        starts.append(x_from_sample(vert["vertices"]["params"][j],
                                    vert["vertices"]["disturbance_Nm"][j]))
        mc = [r["result"] for r in _done_results(store, "mc")]
        if mc:
            m = montecarlo.concat_metrics(mc)
            s = montecarlo.concat_samples(mc)
            j = _worst_index(metric, list(m[metric]))
            starts.append(x_from_sample(list(s["params"][j]), list(s["disturbance_Nm"][j])))
        return [{"metric": metric, "maxiter": p["maxiter"], "popsize": p["popsize"],
                 "starts": starts, "gains": {}}]
    if stage == "refine":
        best = best_grid_point(_done_results(store, "grid"), p)
        return [{"start": best["params"]}]
    if stage in ("verify_vertices", "verify_mc"):
        refined = _done_results(store, "refine")[0]["result"]["best"]
        if stage == "verify_vertices":
            return [{"gains": refined}]
        return _chunks(p["verify_samples"], 256, refined) if p["verify_samples"] else []
    raise ValueError(f"unknown stage {stage!r}")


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
    if stage in ("search", "refine"):
        return 1
    per_point = {"grid": 64, "vertices": 64, "verify_vertices": 64}.get(stage)
    if per_point is None and stage in ("mc", "verify_mc"):
        per_point = spec.params.get("batch", 256)
    if per_point is None:
        per_point = spec.params.get("directions", 8)
    by_size = max(1, _SAMPLES_PER_TASK // max(1, per_point))
    by_balance = max(1, math.ceil(n_points / max(1, 2 * workers)))
    return max(1, min(by_size, by_balance))


def analyse(spec: dict[str, Any], store: StudyStore) -> dict[str, Any]:
    """Summary of a study from its store (never recomputes a simulation)."""
    kind = spec["study"]["kind"]
    criteria = spec["criteria"]
    params = spec[kind]
    out: dict[str, Any] = {"kind": kind, "status": store.status()}
    if kind in ("sweep", "tune"):
        grid = _done_results(store, "grid")
        out["sweep"] = sweep.analyse(grid)
    if kind in ("montecarlo", "worstcase"):
        vert = _done_results(store, "vertices")
        mc = [r["result"] for r in _done_results(store, "mc")]
        out["vertices"] = vert[0]["result"]["summary"] if vert else None
        out["montecarlo"] = montecarlo.analyse(mc, criteria,
                                               vert[0]["result"] if vert else None)
    if kind == "worstcase":
        found = _done_results(store, "search")
        out["search"] = found[0]["result"] if found else None
    if kind == "region":
        rows = []
        for r in _done_results(store, "region"):
            s = r["result"]["summary"]
            rows.append({"offset_m": r["params"]["offset_m"],
                         "torque_limit_Nm": r["params"]["torque_limit_Nm"],
                         "directions": r["params"]["directions"],
                         "failed": s["failed_samples"],
                         "diverged": int(sum(r["result"]["metrics"]["diverged"])),
                         "worst": s["worst"]})
        out["region"] = rows
    if kind == "tune":
        ref = _done_results(store, "refine")
        out["refine"] = ref[0]["result"] if ref else None
        vv = _done_results(store, "verify_vertices")
        out["verify_vertices"] = vv[0]["result"]["summary"] if vv else None
        vmc = [r["result"] for r in _done_results(store, "verify_mc")]
        out["verify_montecarlo"] = montecarlo.analyse(vmc, criteria) if vmc else None
        if ref:
            out["tuned_objective"] = objective_value(
                vv[0]["result"]["metrics"], params) if vv else None
    return out
