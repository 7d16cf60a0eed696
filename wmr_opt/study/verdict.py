"""The verification verdict of a tuning study: whether the tuned gains proved themselves.

A tuned config passes when every stage of the study ran, every vertex of the box meets
every criterion, and the Monte Carlo verification has at least the samples that bound the
failure probability by the spec's ``max_failure_probability`` at its ``confidence``, with
the bound reached. The verdict records what it was verified under, so a config is never
used under other conditions without being told.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

import numpy as np

from wmr_opt.sim.metrics import LOWER_BOUND_METRICS
from wmr_opt.sim.scenario import Scenario
from wmr_opt.study.montecarlo import clopper_pearson_upper, zero_failure_samples
from wmr_opt.study.stages import done_results
from wmr_opt.study.store import StudyStore

#: Worst-case metrics copied into the verification record.
_KEEP = ("max_error_m", "rms_error_m", "peak_wheel_torque_Nm", "t_settle_1mm_s",
         "torque_variation_Nm_per_s", "s1_switches_per_s", "s2_switches_per_s")


def scenario_hash(resolved: dict[str, Any]) -> str:
    """SHA-256 of the canonical JSON of a resolved scenario."""
    text = json.dumps(resolved, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def failed_vertices(metrics: dict[str, list], criteria: dict[str, float]
                    ) -> dict[str, list[int]]:
    """Criterion (or ``"diverged"``) -> indices of the vertices that violate it."""
    out: dict[str, list[int]] = {}
    diverged = np.asarray(metrics["diverged"], dtype=bool)
    if diverged.any():
        out["diverged"] = np.flatnonzero(diverged).tolist()
    for name, bound in criteria.items():
        v = np.asarray(metrics[name], dtype=float)
        with np.errstate(invalid="ignore"):
            bad = ~(v >= bound) if name in LOWER_BOUND_METRICS else ~(v <= bound)
        if bad.any():
            out[name] = np.flatnonzero(bad).tolist()
    return out


def _vertices_record(store: StudyStore, criteria: dict[str, float]) -> dict[str, Any]:
    done = done_results(store, "verify_vertices")
    if not done:
        return {"samples": 0, "failed": 0, "passed": False, "failed_by_criterion": {}}
    result = done[0]["result"]
    summary = result["summary"]
    return {"samples": summary["samples"], "failed": summary["failed_samples"],
            "passed": bool(summary["passed"]),
            "failed_by_criterion": failed_vertices(result["metrics"], criteria),
            **{f"worst_{k}": summary["worst"].get(k) for k in _KEEP}}


def verification(scenario: Scenario, spec: dict[str, Any], store: StudyStore,
                 status: dict[str, Any], analysis: dict[str, Any]) -> dict[str, Any]:
    """The ``[verification]`` record of a tuned config, with ``passed`` and ``reasons``.

    Parameters
    ----------
    scenario : Scenario
        The study's scenario.
    spec : dict
        The resolved spec (``criteria``, ``tune`` parameters).
    store : StudyStore
        The open store.
    status : dict
        :func:`wmr_opt.study.stages.study_status` of the store.
    analysis : dict
        :func:`wmr_opt.study.analysis.analyse` of the store.
    """
    criteria = spec["criteria"]
    tune = spec["tune"]
    p_max, confidence = tune["max_failure_probability"], tune["confidence"]
    needed = zero_failure_samples(p_max, confidence)
    reasons = []
    if not status["complete"]:
        reasons.append("stages not complete: " + ", ".join(
            f"{k} ({v})" for k, v in status["stages"].items() if v != "done"))
    vertices = _vertices_record(store, criteria)
    if vertices["samples"] and not vertices["passed"]:
        reasons.append(f"{vertices['failed']} of {vertices['samples']} vertices fail: "
                       + "; ".join(f"{k} at vertices {v}"
                                   for k, v in vertices["failed_by_criterion"].items()))
    mc = analysis.get("verify_montecarlo") or {}
    n, k = int(mc.get("samples", 0)), int(mc.get("failures", 0))
    upper = clopper_pearson_upper(k, n, confidence)
    if n < needed:
        reasons.append(f"Monte Carlo: {n} samples, fewer than the {needed} that bound the "
                       f"failure probability by {p_max:g} at {confidence:g}")
    elif upper > p_max:
        reasons.append(f"Monte Carlo: {k} failures in {n} samples, failure probability "
                       f"<= {upper:.3g} at {confidence:g}, above {p_max:g}")
    return {
        "passed": not reasons, "reasons": reasons, "vertices": vertices,
        "montecarlo": {"samples": n, "failures": k, "failure_upper": upper,
                       "confidence": confidence, "max_failure_probability": p_max,
                       "required_samples": needed},
        "verified_under": verified_under(scenario, criteria),
    }


def verified_under(scenario: Scenario, criteria: dict[str, float]) -> dict[str, Any]:
    """What a verification holds for: the scenario, box, criteria and measurement model."""
    return {
        "scenario_hash": scenario_hash(scenario.resolved),
        "uncertainty": scenario.resolved["uncertainty"],
        "criteria": dict(criteria),
        "control_period_s": scenario.controller.control_period_s,
        "measurement": scenario.measurement_record(),
    }
