"""After a run: the analysis (``summary.json``), the tuned config and the HTML report."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from wmr_opt.config import write_text_atomic
from wmr_opt.sim.scenario import scenario_from_dict
from wmr_opt.study import plan
from wmr_opt.study.store import StudyStore
from wmr_opt.study.tune import tuned_document, write_tuned


def _clean_json(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean_json(v) for v in value]
    return value


def _verification(analysis: dict[str, Any]) -> dict[str, Any]:
    vv = analysis.get("verify_vertices") or {}
    mc = analysis.get("verify_montecarlo") or {}
    keep = ("max_error_m", "rms_error_m", "peak_wheel_torque_Nm", "t_settle_1mm_s",
            "torque_variation_Nm_per_s", "s1_switches_per_s", "s2_switches_per_s")
    out: dict[str, Any] = {
        "vertices": {"samples": vv.get("samples", 0), "failed": vv.get("failed_samples", 0),
                     "passed": bool(vv.get("passed", False)),
                     **{f"worst_{k}": vv.get("worst", {}).get(k) for k in keep}},
    }
    if mc:
        out["montecarlo"] = {"samples": mc["samples"], "failures": mc["failures"],
                             "failure_upper_95": mc["failure_upper_95"]}
    return out


def finish(out_dir: str | Path, write_html: bool = True) -> dict[str, Any]:
    """Analyse the store in ``out_dir`` and write the outputs.

    Writes ``summary.json``, ``tuned.toml`` (tune studies) and the report; returns the
    analysis.
    """
    out = Path(out_dir)
    with StudyStore(out) as store:
        spec = store.spec()
        meta = store.meta()
        analysis = plan.analyse(spec, store)
        if spec["study"]["kind"] == "tune" and analysis.get("refine") and \
                analysis.get("verify_vertices"):
            scenario = scenario_from_dict(spec["scenario"])
            doc = tuned_document(spec["study"]["name"], meta.get("spec_hash", ""),
                                 meta.get("code_version", ""), scenario,
                                 analysis["refine"]["best"], _verification(analysis))
            analysis["tuned_hash"] = write_tuned(out / "tuned.toml", doc)
        write_text_atomic(out / "summary.json", json.dumps(_clean_json(analysis), indent=1))
        if write_html:
            from wmr_opt.report.study_report import write_report

            analysis["report"] = str(write_report(out, analysis, store))
    return analysis
