"""A tuned config must prove itself: verified or written only as an unverified candidate."""

import json
import math
import tomllib
from pathlib import Path

import pytest
from click.testing import CliRunner
from scipy.stats import binom

from wmr_opt.cli import cli
from wmr_opt.config import dump_toml
from wmr_opt.control.smc import SMCConfig
from wmr_opt.control.tuned import load_tuned, tuned_document, write_tuned
from wmr_opt.errors import ConfigError
from wmr_opt.model.params import RobotParams, UncertaintyBox
from wmr_opt.study.montecarlo import clopper_pearson_upper, zero_failure_samples
from wmr_opt.study.runner import run_study
from wmr_opt.study.spec import spec_from_dict
from wmr_opt.study.stages import study_status
from wmr_opt.study.store import StudyStore

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def _tune_doc(**criteria):
    doc = tomllib.loads((STUDIES / "tune_smoke.toml").read_text())
    doc["study"]["scenario"] = str(STUDIES / "paper.toml")
    doc["tune"]["refine_evaluations"] = 2
    doc["criteria"].update(criteria)
    return doc


def _write_spec(tmp_path, doc):
    path = tmp_path / "spec.toml"
    path.write_text(dump_toml(doc))
    return path


@pytest.fixture(scope="module")
def failed_tune(tmp_path_factory):
    """A tune whose criteria no gains can meet (1 um), run through the CLI."""
    tmp = tmp_path_factory.mktemp("failed")
    spec = _write_spec(tmp, _tune_doc(max_error_m=1e-6))
    res = CliRunner().invoke(cli, ["study", "run", str(spec), "--out", str(tmp / "out"),
                                   "--workers", "0", "--quiet", "--no-report"])
    return tmp / "out", res


def test_failed_tune_exits_4_and_writes_only_a_candidate(failed_tune):
    out, res = failed_tune
    assert res.exit_code == 4, res.output
    assert "verification FAILED" in res.output
    assert "max_error_m at vertices [0, 1," in res.output  # names criterion and vertices
    assert (out / "candidate.toml").exists() and not (out / "tuned.toml").exists()
    doc = tomllib.loads((out / "candidate.toml").read_text())
    assert doc["verification"]["passed"] is False
    assert doc["verification"]["vertices"]["failed"] == 64
    assert doc["verification"]["vertices"]["failed_by_criterion"]["max_error_m"] == \
        list(range(64))


def test_unverified_config_is_refused_unless_asked(failed_tune):
    out, _ = failed_tune
    with pytest.raises(ConfigError, match="unverified tuned config"):
        load_tuned(out / "candidate.toml")
    res = CliRunner().invoke(cli, ["simulate", str(STUDIES / "paper.toml"), "--controller",
                                   str(out / "candidate.toml"), "--json"])
    assert res.exit_code == 2
    assert "unverified tuned config" in res.output and "--unverified" in res.output
    ok = CliRunner().invoke(cli, ["simulate", str(STUDIES / "paper.toml"), "--controller",
                                  str(out / "candidate.toml"), "--unverified", "--json"])
    assert ok.exit_code == 0, ok.output
    payload = json.loads(ok.stdout.strip().splitlines()[-1])
    assert "--unverified" in payload["warning"]
    text = CliRunner().invoke(cli, ["simulate", str(STUDIES / "paper.toml"), "--controller",
                                    str(out / "candidate.toml"), "--unverified"])
    assert text.exit_code == 0 and "warning: controller" in text.stdout


def test_verified_config_records_its_conditions_and_refuses_another_box(tmp_path):
    spec = _write_spec(tmp_path, _tune_doc())
    res = CliRunner().invoke(cli, ["study", "run", str(spec), "--out", str(tmp_path / "out"),
                                   "--workers", "0", "--quiet", "--no-report"])
    assert res.exit_code == 0, res.output
    tuned = load_tuned(tmp_path / "out" / "tuned.toml")
    assert tuned.verified
    under = tuned.verified_under
    assert under["criteria"] == {"max_error_m": 0.001}
    assert under["uncertainty"]["mass"] == 0.2 and under["control_period_s"] == 0.001
    assert len(under["scenario_hash"]) == 64 and under["measurement"]["model"] == "ideal"
    mc = tuned.document["verification"]["montecarlo"]
    assert mc["samples"] >= mc["required_samples"] == zero_failure_samples(0.1, 0.95) == 29
    other = tmp_path / "other_box.toml"
    other.write_text((STUDIES / "paper.toml").read_text().replace("mass = 0.2", "mass = 0.3"))
    assert "mass = 0.3" in other.read_text()
    refused = CliRunner().invoke(cli, ["simulate", str(other), "--controller",
                                       str(tmp_path / "out" / "tuned.toml")])
    assert refused.exit_code == 2 and "--other-box" in refused.output
    allowed = CliRunner().invoke(cli, ["simulate", str(other), "--controller",
                                       str(tmp_path / "out" / "tuned.toml"), "--other-box"])
    assert allowed.exit_code == 0, allowed.output


def test_interrupted_tune_counts_unreached_stages_and_writes_no_tuned_config(tmp_path):
    spec = spec_from_dict(_tune_doc(), base_dir=STUDIES)

    def stop_after_grid(count):
        if count == 2:  # both grid points committed; refine not reached
            raise KeyboardInterrupt

    part = run_study(spec, tmp_path, workers=0, show_progress=False, on_commit=stop_after_grid)
    assert part.interrupted and not part.complete
    with StudyStore(tmp_path) as store:
        st = study_status("tune", store)
    assert st["done"] == st["total"] == 2 and st["pending"] == 0
    assert st["stages_not_reached"] == ["refine", "verify_vertices", "verify_mc"]
    assert not st["complete"]
    res = CliRunner().invoke(cli, ["study", "status", str(tmp_path)])
    assert "3 stage(s) not reached (refine, verify_vertices, verify_mc)" in res.output
    assert "not complete" in res.output
    rep = CliRunner().invoke(cli, ["study", "report", str(tmp_path)])
    assert rep.exit_code == 0, rep.output
    assert not (tmp_path / "tuned.toml").exists() and not (tmp_path / "candidate.toml").exists()


def test_verify_samples_below_the_bound_are_refused():
    doc = _tune_doc()
    doc["tune"].pop("max_failure_probability")
    doc["tune"]["verify_samples"] = 100
    with pytest.raises(ConfigError, match=r"tune.verify_samples: expected at least 299"):
        spec_from_dict(doc, base_dir=STUDIES)
    doc["tune"]["verify_samples"] = 0
    with pytest.raises(ConfigError, match=r"tune.verify_samples"):
        spec_from_dict(doc, base_dir=STUDIES)
    doc["tune"].pop("verify_samples")
    assert spec_from_dict(doc, base_dir=STUDIES).params["verify_samples"] == 299


@pytest.mark.parametrize(("p", "conf"), [(0.01, 0.95), (0.1, 0.95), (1e-5, 0.95), (0.05, 0.99)])
def test_zero_failure_sample_count_is_the_smallest_that_bounds_p(p, conf):
    n = zero_failure_samples(p, conf)
    assert clopper_pearson_upper(0, n, conf) <= p < clopper_pearson_upper(0, n - 1, conf)
    # with no failure in n samples, a failure probability p is rejected at `conf`
    assert binom.cdf(0, n, p) <= 1 - conf < binom.cdf(0, n - 1, p)


@pytest.mark.parametrize(("k", "n"), [(0, 50), (1, 50), (3, 300), (10, 1000)])
def test_clopper_pearson_upper_against_the_binomial(k, n):
    upper = clopper_pearson_upper(k, n, 0.95)
    assert binom.cdf(k, n, upper) == pytest.approx(0.05, abs=1e-9)
    assert math.isfinite(upper) and k / n < upper < 1


def _written(tmp_path, verification):
    doc = tuned_document(SMCConfig(gamma=4.0), RobotParams(), UncertaintyBox(),
                         verification, {"study": "unit"})
    if verification is None:
        doc.pop("verification")
    path = tmp_path / "t.toml"
    write_tuned(path, doc)  # a valid hash: only the verification decides
    return path


@pytest.mark.parametrize(("verification", "reason"), [
    ({"passed": False, "reasons": ["2 of 64 vertices fail"]}, "2 of 64 vertices fail"),
    ({"passed": "true", "reasons": []}, "no verification"),  # a string is not a pass
    ({"passed": 1, "reasons": []}, "no verification"),
    ({"reasons": []}, "no verification"),
    (None, "no verification"),
])
def test_load_tuned_accepts_only_verification_passed_true(tmp_path, verification, reason):
    path = _written(tmp_path, verification)
    with pytest.raises(ConfigError, match=rf"t\.toml: unverified tuned config \({reason}\)"):
        load_tuned(path)
    tuned = load_tuned(path, allow_unverified=True)
    assert not tuned.verified and tuned.controller.gamma == (4.0, 4.0)


def test_load_tuned_accepts_a_passed_verification(tmp_path):
    tuned = load_tuned(_written(tmp_path, {"passed": True, "reasons": []}))
    assert tuned.verified and tuned.controller.gamma == (4.0, 4.0)
