"""``wmr-opt run``'s verdict of a certification: exit status 4 when it does not certify.

A run whose Monte Carlo stage is a certification (``certify_smoke.toml``: 59 samples of 6 s
in the camera loop), run alone (``--only montecarlo``): with the spec's criteria it
certifies (exit 0); with a criterion no sample can meet it cannot (exit 4), and the page
and summary.md open with that verdict.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from wmr_opt.cli import cli
from wmr_opt.report.run_verdict import EXIT_UNVERIFIED, run_verdict

STUDIES = Path(__file__).resolve().parents[2] / "studies"

pytestmark = pytest.mark.integration


def _run(tmp_path: Path, criteria: str) -> tuple[Path, object]:
    spec = tmp_path / "certify_run.toml"
    # paper.toml's [run.montecarlo] sets 16384 samples: give the 59 the target plans
    spec.write_text(f'[run]\nextends = "{STUDIES / "paper_smoke.toml"}"\n'
                    f'[run.smoke.montecarlo]\nstudy = "{STUDIES / "certify_smoke.toml"}"\n'
                    f'"montecarlo.samples" = 59\n"montecarlo.batch" = 16\n{criteria}')
    out = tmp_path / "out"
    res = CliRunner().invoke(cli, ["run", str(spec), "--out", str(out), "--quiet", "--only",
                                   "montecarlo"])
    return out, res


@pytest.mark.parametrize("criteria, certified", [
    ("", True), ('"criteria.max_error_m" = 1e-9\n', False)])
def test_a_certification_that_fails_exits_4(tmp_path, criteria, certified):
    out, res = _run(tmp_path, criteria)
    summary = json.loads((out / "montecarlo" / "study" / "summary.json").read_text())
    assert summary["certification"]["certified"] is certified
    verdict = run_verdict(out)
    check = next(c for c in verdict.checks if c.name == "certification (montecarlo)")
    assert check.passed is certified
    assert res.exit_code == (0 if certified else EXIT_UNVERIFIED), res.output
    assert check.line in res.output
    headline = verdict.headline
    assert headline.startswith("passed" if certified else "FAILED: certification (montecarlo)")
    assert (out / "summary.md").read_text().splitlines()[2] == f"**Verdict: {headline}**"
    assert f"Verdict: {headline}" in (out / "index.html").read_text()
