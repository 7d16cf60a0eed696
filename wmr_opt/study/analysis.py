"""The analysis of a study's store: what ``summary.json`` and the report show.

Nothing is recomputed: every number comes from stored results.
"""

from __future__ import annotations

from typing import Any

from wmr_opt.study import certify, montecarlo, sweep
from wmr_opt.study.stages import done_results as _done_results
from wmr_opt.study.store import StudyStore
from wmr_opt.study.tune import objective_value


def analyse(spec: dict[str, Any], store: StudyStore) -> dict[str, Any]:
    """Summary of a study from its store (never recomputes a simulation)."""
    kind = spec["study"]["kind"]
    criteria = spec["criteria"]
    params = spec[kind]
    out: dict[str, Any] = {"kind": kind, "status": store.status()}
    if kind in ("sweep", "tune"):
        grid = _done_results(store, "grid")
        out["sweep"] = sweep.analyse(grid, params.get("axes"), criteria)
    if kind in ("montecarlo", "worstcase"):
        vert = _done_results(store, "vertices")
        mc = [r["result"] for r in _done_results(store, "mc")]
        out["vertices"] = vert[0]["result"]["summary"] if vert else None
        out["montecarlo"] = montecarlo.analyse(mc, criteria,
                                               vert[0]["result"] if vert else None)
    if certify.target_of(kind, params) is not None:
        mc_out = out["montecarlo"]
        out["certification"] = certify.certification(
            params, mc_out["failures"], mc_out["samples"],
            store.stop_record(certify.STAGE) is not None)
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
