"""Certification studies: the sample count from a target, the verdict, and the early stop."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest
from click.testing import CliRunner

from wmr_opt.cli import cli
from wmr_opt.config import dump_toml
from wmr_opt.errors import ConfigError
from wmr_opt.study.certify import unreachable
from wmr_opt.study.montecarlo import clopper_pearson_upper, zero_failure_samples
from wmr_opt.study.runner import run_study
from wmr_opt.study.spec import load_spec, spec_from_dict
from wmr_opt.study.store import StudyStore

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def _smoke_doc(**montecarlo):
    doc = tomllib.loads((STUDIES / "certify_smoke.toml").read_text())
    doc["study"]["scenario"] = str(STUDIES / "paper.toml")
    doc["montecarlo"].update(montecarlo)
    return doc


def _impossible_doc():
    """The smoke with a criterion no sample meets (1 um), one chunk per task."""
    doc = _smoke_doc(batch=8)
    doc["criteria"]["max_error_m"] = 1e-6
    doc["study"]["points_per_task"] = 1
    return doc


def _run_cli(tmp_path, doc, out_name="out", workers="0"):
    spec = tmp_path / "spec.toml"
    spec.write_text(dump_toml(doc))
    out = tmp_path / out_name
    res = CliRunner().invoke(cli, ["study", "run", str(spec), "--out", str(out),
                                   "--workers", workers, "--quiet"])
    return out, res


def _last_line(res):
    return res.output.strip().splitlines()[-1]


def _mc_chunks(out):
    with StudyStore(out) as st:
        return [r for r in st.points(stage="mc")]


@pytest.mark.parametrize("target, confidence", [(1e-5, 0.95), (0.05, 0.95), (0.01, 0.99)])
def test_the_sample_count_is_the_zero_failure_count_of_the_target(target, confidence):
    spec = spec_from_dict(_smoke_doc(target_failure_probability=target,
                                     confidence=confidence))
    n = spec.params["samples"]
    assert n == zero_failure_samples(target, confidence)
    assert clopper_pearson_upper(0, n, confidence) <= target
    assert clopper_pearson_upper(0, n - 1, confidence) > target
    assert spec.resolved["montecarlo"]["target_failure_probability"] == target
    assert spec.resolved["montecarlo"]["confidence"] == confidence


def test_the_shipped_specs_plan_their_targets():
    assert load_spec(STUDIES / "certify.toml").params["samples"] == 299572
    assert load_spec(STUDIES / "certify_smoke.toml").params["samples"] == 59
    # confidence defaults to 95 %
    doc = _smoke_doc()
    del doc["montecarlo"]["confidence"]
    assert spec_from_dict(doc).params == {**spec_from_dict(_smoke_doc()).params,
                                          "confidence": 0.95}


def test_more_samples_than_needed_are_taken_and_tolerate_failures():
    spec = spec_from_dict(_smoke_doc(samples=200))
    assert spec.params["samples"] == 200
    # one failure in 59 planned samples makes 5 % unreachable; in 200 it does not
    assert unreachable(1, 59, 0.05, 0.95)
    assert not unreachable(1, 200, 0.05, 0.95)
    assert not unreachable(0, 59, 0.05, 0.95)


def test_fewer_samples_than_the_target_needs_is_an_error_naming_both_keys():
    with pytest.raises(ConfigError) as err:
        spec_from_dict(_smoke_doc(samples=58))
    text = str(err.value)
    assert "montecarlo.samples" in text and "montecarlo.target_failure_probability" in text
    assert "59" in text and "58" in text


def test_a_plain_monte_carlo_resolves_as_before():
    spec = load_spec(STUDIES / "monte_carlo.toml")
    assert "target_failure_probability" not in spec.params
    assert "confidence" not in spec.params


def test_the_smoke_certifies_and_reports_the_bound_reached(tmp_path):
    out, res = _run_cli(tmp_path, _smoke_doc())
    assert res.exit_code == 0, res.output
    bound = clopper_pearson_upper(0, 59, 0.95)
    assert _last_line(res) == f"certified: P_fail <= {bound:.3g} at confidence 0.95 with " \
                              "59 samples"
    cert = json.loads((out / "summary.json").read_text())["certification"]
    assert cert["certified"] and not cert["stopped_early"]
    assert (cert["samples"], cert["failures"], cert["planned_samples"]) == (59, 0, 59)
    assert cert["failure_upper"] == clopper_pearson_upper(cert["failures"], cert["samples"],
                                                          cert["confidence"])
    assert cert["failure_upper"] <= cert["target_failure_probability"] == 0.05
    page = (out / "report" / "index.html").read_text()
    assert 'class="verdict pass"' in page and "CERTIFIED" in page


def test_an_impossible_criterion_stops_after_the_first_chunk_and_resumes_as_is(tmp_path):
    out, res = _run_cli(tmp_path, _impossible_doc())
    assert res.exit_code == 4, res.output
    chunks = _mc_chunks(out)
    assert [c.params["chunk"] for c in chunks] == [0]  # 1 of 8 planned chunks ran
    assert all(c.status == "done" for c in chunks)
    best = clopper_pearson_upper(8, 59, 0.95)
    assert _last_line(res) == ("target unreachable: 8 failures in 8 samples; upper bound 1 > "
                               f"target 0.05 (at best {best:.3g} had all 59 planned samples "
                               "been run)")
    summary = json.loads((out / "summary.json").read_text())
    cert = summary["certification"]
    assert not cert["certified"] and cert["stopped_early"]
    assert cert["failure_upper"] == clopper_pearson_upper(8, 8, 0.95)
    page = (out / "report" / "index.html").read_text()
    assert 'class="verdict fail"' in page and "NOT CERTIFIED" in page
    # a re-run computes nothing, keeps the verdict and the status code
    again = CliRunner().invoke(cli, ["study", "run", str(tmp_path / "spec.toml"), "--out",
                                     str(out), "--workers", "0", "--quiet"])
    assert again.exit_code == 4, again.output
    assert "(0 computed this run" in again.output
    assert _last_line(again) == _last_line(res)
    assert json.loads((out / "summary.json").read_text())["certification"] == cert
    status = CliRunner().invoke(cli, ["study", "status", str(out), "--json"])
    assert json.loads(status.output)["complete"] is True
    assert json.loads(status.output)["certification"] == cert
    text = CliRunner().invoke(cli, ["study", "status", str(out)])
    assert text.output.strip().splitlines()[-1] == cert["verdict"]


def test_a_run_interrupted_before_its_stop_was_kept_stops_on_resume(tmp_path):
    spec = spec_from_dict(_impossible_doc())

    def stop_after_chunk_0(count):
        if count == 2:  # the vertices, then chunk 0 (every sample failed)
            raise KeyboardInterrupt

    cut = run_study(spec, tmp_path, workers=0, show_progress=False,
                    on_commit=stop_after_chunk_0)
    assert cut.interrupted and not cut.stopped_early
    with StudyStore(tmp_path) as st:
        assert st.stop_record("mc") is None
    rest = run_study(spec, tmp_path, workers=0, show_progress=False)
    assert rest.complete and rest.computed == 0
    assert rest.stopped_early.startswith("target unreachable: 8 failures in 8 samples;")
    with StudyStore(tmp_path) as st:
        assert st.stop_record("mc")["chunks"] == [0]
        assert st.status() == {"total": 2, "done": 2, "failed": 0, "pending": 0}


def test_worker_processes_stop_dispatching_once_the_target_is_unreachable(tmp_path):
    spec = spec_from_dict(_impossible_doc())
    run = run_study(spec, tmp_path, workers=2, show_progress=False)
    assert run.complete and run.stopped_early
    chunks = _mc_chunks(tmp_path)
    # the chunk that fired the stop and at most the one running beside it; 6+ never ran
    assert 1 <= len(chunks) <= 2 and all(c.status == "done" for c in chunks)
