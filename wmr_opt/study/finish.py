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
from wmr_opt.study.stages import study_status
from wmr_opt.study.store import StudyStore
from wmr_opt.study.verdict import verification


def _write_tuned_or_candidate(out: Path, spec: dict[str, Any], meta: dict[str, Any],
                               store: StudyStore, analysis: dict[str, Any]) -> None:
    """``tuned.toml`` if the verification passed, else ``candidate.toml`` (unverified)."""
    scenario = scenario_from_dict(spec["scenario"])
    status = study_status("tune", store)
    record = verification(scenario, spec, store, status, analysis)
    analysis["verification"] = record
    controller = controller_config(scenario, analysis["refine"]["best"])
    provenance = {"study": spec["study"]["name"], "spec_hash": meta.get("spec_hash", ""),
                  "code_version": meta.get("code_version", "")}
    doc = tuned_document(controller, scenario.nominal, scenario.uncertainty, record,
                         provenance)
    good, other = ("tuned.toml", "candidate.toml") if record["passed"] else \
        ("candidate.toml", "tuned.toml")
    analysis["tuned_file"] = str(out / good)
    analysis["tuned_hash"] = write_tuned(out / good, doc)
    (out / other).unlink(missing_ok=True)  # never leave a stale config of the other kind


def finish(out_dir: str | Path, store: StudyStore) -> dict[str, Any]:
    """Analyse the open store of ``out_dir``; write ``summary.json`` and the tuned config.

    A tuning study writes ``tuned.toml`` only when its verification passed
    (:func:`wmr_opt.study.verdict.verification`), and otherwise its best gains as
    ``candidate.toml``, marked unverified. Returns the analysis (what the report draws).
    """
    out = Path(out_dir)
    spec = store.spec()
    analysis = study_analysis.analyse(spec, store)
    if spec["study"]["kind"] == "tune" and analysis.get("refine"):
        _write_tuned_or_candidate(out, spec, store.meta(), store, analysis)
    write_text_atomic(out / "summary.json", json.dumps(json_ready(analysis), indent=1))
    return analysis
