"""After a run: the analysis (``summary.json``) and, for tuning, the tuned config.

The HTML report is drawn one layer up (:mod:`wmr_opt.report`), from the same analysis.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from wmr_opt.config import json_ready, write_text_atomic
from wmr_opt.control.tuned import tuned_document, write_tuned
from wmr_opt.sim.scenario import scenario_from_dict
from wmr_opt.study import analysis as study_analysis
from wmr_opt.study.evaluate import controller_config
from wmr_opt.study.store import StudyStore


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


def finish(out_dir: str | Path, store: StudyStore) -> dict[str, Any]:
    """Analyse the open store of ``out_dir`` and write ``summary.json`` (and ``tuned.toml``).

    Returns the analysis (what the report draws).
    """
    out = Path(out_dir)
    spec = store.spec()
    meta = store.meta()
    analysis = study_analysis.analyse(spec, store)
    if spec["study"]["kind"] == "tune" and analysis.get("refine") and \
            analysis.get("verify_vertices"):
        scenario = scenario_from_dict(spec["scenario"])
        controller = controller_config(scenario, analysis["refine"]["best"])
        provenance = {"study": spec["study"]["name"], "spec_hash": meta.get("spec_hash", ""),
                      "code_version": meta.get("code_version", "")}
        doc = tuned_document(controller, scenario.nominal, scenario.uncertainty,
                             _verification(analysis), provenance)
        analysis["tuned_hash"] = write_tuned(out / "tuned.toml", doc)
    write_text_atomic(out / "summary.json", json.dumps(json_ready(analysis), indent=1))
    return analysis
