"""``wmr-opt run studies/paper_smoke.toml`` end to end, its report, its resume.

One run of the whole pipeline at the smoke sizes (the CI budget is two minutes), shared by
the tests of this module: the page holds every section with the numbers the stores and
the stages' records hold; a second run computes nothing; ``wmr-opt report`` rewrites the
page from OUT alone; the page renders in headless Chromium.
"""

from __future__ import annotations

import html
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from wmr_opt.cli import cli
from wmr_opt.report.html import format_value
from wmr_opt.report.run_layout import STAGES, read_result
from wmr_opt.report.run_verdict import run_verdict
from wmr_opt.study import analysis as study_analysis
from wmr_opt.study.runner import require_store

STUDIES = Path(__file__).resolve().parents[2] / "studies"

pytestmark = [pytest.mark.slow, pytest.mark.integration]


@pytest.fixture(scope="module")
def run_out(tmp_path_factory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("run") / "paper_smoke"
    res = CliRunner().invoke(cli, ["run", str(STUDIES / "paper_smoke.toml"), "--out", str(out),
                                   "--quiet"])
    _assert_exit_matches_verdict(res, out)
    return out, res.output


def _assert_exit_matches_verdict(res, out: Path) -> None:
    """The exit status is 0 iff every check passed; 4 tuning/certification, 5 deployment."""
    verdict = run_verdict(out)
    failed = {c.name for c in verdict.failed}
    expected = 0 if not failed else 4 if failed - {"deployment check"} else 5
    assert res.exit_code == expected, res.output
    assert f"verdict: {verdict.headline}" in res.output


def _page(out: Path) -> str:
    """The page's text: tags removed, entities decoded, whitespace runs as one space."""
    text = re.sub(r"<[^>]+>", "", (out / "index.html").read_text())
    return re.sub(r"\s+", " ", html.unescape(text))


def test_every_stage_ran_and_the_report_path_is_printed_last(run_out):
    out, output = run_out
    assert output.strip().splitlines()[-1] == f"report: {out / 'index.html'}"
    for stage in STAGES:
        rec = read_result(out, stage)
        assert rec is not None and rec["status"] == "ran", (stage, rec and rec["data"])
    run = json.loads((out / "run.json").read_text())
    assert run["spec"]["scale"] == "smoke" and run["seconds"] > 0


def test_the_page_has_every_section_and_none_is_missing(run_out):
    out, _ = run_out
    page = (out / "index.html").read_text()
    for anchor in ("plan", "simulate", "claims", "sweep", "montecarlo", "camera_sweep",
                   "vision", "tune", "deploy", "spec"):
        assert f'id="{anchor}"' in page, anchor
    assert 'class="missing"' not in page
    for src in re.findall(r'<img src="([^"]+)"', page):
        assert (out / src).is_file(), src
        assert src.endswith(".png") and not src.startswith(("/", "http"))  # local, relative
    assert not re.search(r'(src|href)="(https?:)?//', page)  # no network resource
    assert "<style>" in page and "<link" not in page  # inline CSS


def test_every_stage_is_shown_by_the_section_and_template_its_layout_names(run_out):
    from wmr_opt.report.run_layout import RUN_FILE, STAGE_LAYOUTS, read_json
    from wmr_opt.report.run_report import SECTIONS
    from wmr_opt.report.run_sections.common import RunView

    out, _ = run_out
    view = RunView(out, read_json(out / RUN_FILE))
    built = {anchor: build(view) for anchor, build in SECTIONS}
    assert all(section["anchor"] == anchor for anchor, section in built.items())
    for layout in STAGE_LAYOUTS:
        assert built[layout.section]["template"] == layout.template, layout.name


def _analysis(out: Path, stage: str) -> dict:
    with require_store(out / stage / "study") as store:
        return study_analysis.analyse(store.spec(), store)


def test_the_page_shows_the_numbers_the_stores_hold(run_out):
    out, _ = run_out
    page = _page(out)
    mc = _analysis(out, "montecarlo")["montecarlo"]
    assert f"{mc['samples']} samples, {mc['failures']} failures" in page
    assert format_value(mc["failure_upper_95"]) in page
    sw = _analysis(out, "sweep")["sweep"]
    assert f"{sw['passed']} of {sw['total']} gain points pass" in page
    ideal = json.loads((out / "simulate" / "ideal" / "metrics.json").read_text())["metrics"]
    assert format_value(1e3 * ideal["max_error_m"]) in page
    tuned = read_result(out, "tune")["data"]["tuned"]
    assert (out / "tuned.toml").read_text() == (out / tuned).read_text()
    assert re.sub(r"\s+", " ", (out / tuned).read_text().strip().splitlines()[-1]) in page
    summary = (out / "summary.md").read_text()
    assert f"{mc['samples']} samples, {mc['failures']} failures" in summary
    printed = read_result(out, "simulate")["data"]["printed_law"]
    assert printed["diverged"] and f"at {printed['diverged_at_s']:.2f} s" in page


def test_a_second_run_computes_nothing(run_out):
    out, _ = run_out
    before = {s: read_result(out, s)["finished_utc"] for s in STAGES}
    res = CliRunner().invoke(cli, ["run", str(STUDIES / "paper_smoke.toml"), "--out",
                                   str(out), "--quiet"])
    _assert_exit_matches_verdict(res, out)
    assert "0 stage(s) computed" in res.output
    assert all(f"{s}: cached" in res.output for s in STAGES)
    assert {s: read_result(out, s)["finished_utc"] for s in STAGES} == before
    run = json.loads((out / "run.json").read_text())
    assert run["compute_seconds"] == 0.0  # cached stages' old times are not this run's
    assert run["cached_seconds"] == pytest.approx(sum(read_result(out, s)["seconds"]
                                                      for s in STAGES))
    cached = f"0 stages computed in 0 s, {len(STAGES)} cached from an earlier run"
    assert cached in _page(out) and cached in (out / "summary.md").read_text()


def test_the_page_and_the_summary_open_with_the_verdict(run_out):
    out, output = run_out
    verdict = run_verdict(out)
    assert {c.name for c in verdict.checks} >= {"tuning", "deployment check"}
    headline = f"Verdict: {verdict.headline}"
    assert headline.startswith("Verdict: passed (every check: " if verdict.passed else
                               "Verdict: FAILED: ")
    page = _page(out)
    assert page.index(headline) < page.index("Code version") < page.index("The planner")
    summary = (out / "summary.md").read_text().splitlines()
    assert summary[2] == f"**{headline}**"
    for check in verdict.checks:
        assert f"- {check.line}" in summary[:8] and check.line in output


def _extended_spec(tmp_path: Path, tables: str) -> Path:
    spec = tmp_path / "changed.toml"
    spec.write_text(f'[run]\nextends = "{STUDIES / "paper_smoke.toml"}"\n{tables}')
    return spec


def test_a_failed_deployment_check_exits_5_after_writing_the_report(run_out, tmp_path):
    out, _ = run_out
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "index.html").unlink()
    spec = _extended_spec(tmp_path, "[run.deploy]\ntolerance_mm = 0.001\n")  # 1 um
    res = CliRunner().invoke(cli, ["run", str(spec), "--out", str(copy), "--quiet"])
    assert res.exit_code == 5, res.output
    assert "deploy: ran" in res.output and "tune: cached" in res.output
    data = read_result(copy, "deploy")["data"]
    assert data["passed"] is False and data["checks"]["within_tolerance"] is False
    failed = ", ".join(k for k, ok in data["checks"].items() if not ok)
    assert f"deployment check: FAILED ({failed}; see the report's Deployment check " \
        "section)" in res.output
    assert res.output.strip().splitlines()[-1] == f"report: {copy / 'index.html'}"
    assert "Verdict: FAILED: deployment check (passed: tuning)" in _page(copy)
    assert "**Verdict: FAILED: deployment check (passed: tuning)**" in \
        (copy / "summary.md").read_text()


def test_a_failed_tuning_verification_exits_4(run_out, tmp_path):
    out, _ = run_out
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    shutil.rmtree(copy / "tune")  # its store belongs to the tuning with the old criteria
    spec = _extended_spec(tmp_path, '[run.tune]\n"criteria.max_error_m" = 1e-9\n')
    res = CliRunner().invoke(cli, ["run", str(spec), "--out", str(copy), "--quiet"])
    assert res.exit_code == 4, res.output
    assert read_result(copy, "tune")["data"]["verified"] is False
    assert read_result(copy, "deploy")["status"] == "skipped"
    assert "tuning: NOT verified" in res.output
    assert "Verdict: FAILED: tuning" in _page(copy)


def test_a_lost_stage_record_reruns_the_stage_but_no_finished_point(run_out):
    out, _ = run_out
    (out / "sweep" / "result.json").unlink()
    res = CliRunner().invoke(cli, ["run", str(STUDIES / "paper_smoke.toml"), "--out",
                                   str(out), "--quiet", "--only", "sweep"])
    _assert_exit_matches_verdict(res, out)
    assert "(0 computed" in res.output  # the study's store kept every finished point
    assert read_result(out, "sweep")["data"]["computed"] == 0


def test_report_rewrites_the_page_from_out_alone(run_out, tmp_path):
    out, _ = run_out
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "index.html").unlink()
    (copy / "summary.md").unlink()
    res = CliRunner().invoke(cli, ["report", str(copy)])
    assert res.exit_code == 0, res.output
    assert f"verdict: {run_verdict(copy).headline}" in res.output
    assert 'id="deploy"' in (copy / "index.html").read_text()
    assert (copy / "summary.md").read_text().startswith("# wmr_opt run paper_smoke")
    res = CliRunner().invoke(cli, ["report", str(tmp_path / "nothing")])
    assert res.exit_code == 2 and "no run.json" in res.output


def test_the_run_page_renders_in_a_browser(run_out, tmp_path, render_page):
    out, _ = run_out
    shot = tmp_path / "run.png"
    messages = render_page(out / "index.html", shot)
    checked = [m for m in messages if m.startswith("CHECKED")]
    assert checked and checked[0].endswith(" 0 missing"), messages
    assert int(checked[0].split()[1]) >= 20
    assert [m for m in messages if not m.startswith("CHECKED")] == []
    pixels = np.asarray(Image.open(shot).convert("L"))
    assert pixels.std() > 10


def _rows(page_html: str, anchor: str) -> list[list[str]]:
    """The cells of every table row in the section ``anchor`` (text, entities decoded)."""
    start = page_html.index(f'<h2 id="{anchor}"')
    end = page_html.find("<h2 ", start + 1)
    rows = re.findall(r"<tr>(.*?)</tr>", page_html[start:end], re.S)
    return [[html.unescape(re.sub(r"<[^>]+>", "", c)).strip()
             for c in re.findall(r"<t[dh]>(.*?)</t[dh]>", r, re.S)] for r in rows]


def test_one_unit_per_quantity_and_long_parts_collapsed(run_out):
    out, _ = run_out
    page = (out / "index.html").read_text()
    ideal = json.loads((out / "simulate" / "ideal" / "metrics.json").read_text())["metrics"]
    rows = {r[-1]: r for r in _rows(page, "simulate")}
    assert rows["rms_error_m"][:3] == ["RMS position error after rms_after_s", "mm",
                                       format_value(1e3 * ideal["rms_error_m"])]
    assert rows["min_p_norm_mps"][1] == "mm/s"
    assert rows["peak_wheel_torque_Nm"][1:3] == ["N m", format_value(
        ideal["peak_wheel_torque_Nm"])]
    assert not any("[m]" in cell for r in rows.values() for cell in r)
    spec = re.search(r'<details id="resolved-spec"><summary>.*?</summary>\s*<pre>(.*?)</pre>',
                     page, re.S)
    assert spec and "\n" in spec.group(1)  # pretty-printed, inside a collapsed <details>
    run = json.loads((out / "run.json").read_text())
    assert json.loads(html.unescape(spec.group(1))) == run["spec"]
    assert re.search(r'<details class="long"><summary>The gains: \d+ rows', page)
    mc_page = (out / "montecarlo" / "study" / "report" / "index.html").read_text()
    assert "<td>RMS position error after rms_after_s</td><td>mm</td>" in mc_page
