import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from wmr_opt.cli import cli

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "studies" / "paper.toml"

#: A small box (2 x 2 x 2 = 8 corners) keeps the border searches fast.
SMALL_BOX = """
[uncertainty]
mass = 0.2
yaw_inertia = 0.0
wheel_radius = 0.0
half_track = 0.0
d_max_Nm = [0.5, 0.5]
"""


def _scenario(tmp_path, layer="[0.1, 0.3]", camera="camera_rate_hz = 25.0\nlatency_s = 0.04",
              reference=None):
    text = PAPER.read_text().replace("boundary_layer = [0.0, 0.0]",
                                     f"boundary_layer = {layer}")
    start, end = text.index("[uncertainty]"), text.index("[controller]")
    text = text[:start] + SMALL_BOX.strip() + "\n\n" + text[end:]
    if reference is not None:
        start, end = text.index("[reference]"), text.index("[initial]")
        text = text[:start] + reference.strip() + "\n\n" + text[end:]
    text += f"\n[measurement]\n{camera}\n"
    path = tmp_path / "camera.toml"
    path.write_text(text)
    return path


def _run(args):
    return CliRunner().invoke(cli, args, catch_exceptions=False)


def test_analyze_json_reports_the_issue_example(tmp_path):
    res = _run(["analyze", str(_scenario(tmp_path)), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    a = out["analysis"]
    assert a["timing"]["period_s"] == pytest.approx(0.04)
    assert a["surface_rates"]["lambda1_T"] < 1 and a["surface_rates"]["lambda2_T"] < 1
    assert a["scenario_plant"]["stable"] is False
    assert a["worst_vertex"]["corners"] == 8 and a["worst_vertex"]["stable"] is False
    b = a["borders"]
    assert b["required_gain_margin"] == 2.0
    lat = b["largest_latency"]
    assert lat["latency_s"] is None or lat["latency_s"] < 0.04
    assert 0 < b["largest_gain_scale"]["scale"] < 1  # the gains must come down
    assert out["notes"] == [] and out["scenario"]["measurement"]["camera_rate_hz"] == 25.0


def test_analyze_text_and_plot(tmp_path):
    path = _scenario(tmp_path, camera="camera_rate_hz = 60.0\nlatency_s = 0.0")
    res = _run(["analyze", str(path), "--no-borders", "--plot", str(tmp_path / "out")])
    assert res.exit_code == 0, res.output
    assert "scenario plant: stable" in res.output and "worst corner" in res.output
    assert (tmp_path / "out" / "border.png").stat().st_size > 10_000
    saved = json.loads((tmp_path / "out" / "analysis.json").read_text())
    points = saved["border_map"]["points"]
    assert points and {p["simulated"] for p in points} <= {"stable", "unstable", "undecided"}
    agree = [p for p in points if p["simulated"] != "undecided"]
    assert sum((p["simulated"] == "stable") == p["predicted_stable"] for p in agree) \
        >= 0.8 * len(agree)


def test_ideal_loop_is_analysed_at_the_control_period(tmp_path):
    path = _scenario(tmp_path, camera="camera_rate_hz = 0.0")
    out = json.loads(_run(["analyze", str(path), "--json", "--no-borders"]).output)
    assert out["analysis"]["timing"]["period_s"] == 0.001
    assert "control period" in out["notes"][0]


@pytest.mark.parametrize("layer, reference, message", [
    ("[0.0, 0.0]", None, "boundary_layer"),
    ("[0.1, 0.3]", '[reference]\nkind = "figure8"\n', "reference.kind"),
])
def test_what_the_analysis_cannot_handle_is_one_line_and_exit_2(tmp_path, layer, reference,
                                                                 message):
    res = CliRunner().invoke(cli, ["analyze", str(_scenario(tmp_path, layer=layer,
                                                            reference=reference))])
    assert res.exit_code == 2
    assert res.output.count("\n") == 1 and message in res.output
    assert "Traceback" not in res.output


def test_bad_gain_margin_is_refused(tmp_path):
    res = CliRunner().invoke(cli, ["analyze", str(_scenario(tmp_path)), "--gain-margin",
                                   "0.5"])
    assert res.exit_code == 2 and "--gain-margin" in res.output


def test_analyze_with_prediction_uses_the_kernels_multirate_loop(tmp_path):
    path = _scenario(tmp_path, camera="camera_rate_hz = 25.0\nlatency_s = 0.04\n\n"
                                      "[estimator]\npredict = true")
    out = json.loads(_run(["analyze", str(path), "--json"]).output)
    a = out["analysis"]
    assert a["timing"]["predict"] is True
    assert a["scenario_plant"]["stable"] and a["worst_vertex"]["stable"]
    assert a["scenario_plant"]["gain_margin"]["both"] > 10  # the law runs at 1 kHz
    assert a["borders"]["largest_latency"]["latency_s"] > 0.1


@pytest.mark.parametrize("camera, stable, why", [
    ("camera_rate_hz = 25.0\nlatency_s = 0.04\n[estimator]\npredict = true", True,
     "the loop gain never crosses 1"),
    ("camera_rate_hz = 25.0\nlatency_s = 0.04", False,
     "undefined: the closed loop is unstable")])
def test_a_missing_phase_margin_is_said_in_words(tmp_path, camera, stable, why):
    path = _scenario(tmp_path, camera=camera)
    data = json.loads(_run(["analyze", str(path), "--json", "--no-borders"]).output)
    plant = data["analysis"]["scenario_plant"]
    assert plant["stable"] is stable and plant["phase_margin_deg"] == {"u1": None, "u2": None}
    res = _run(["analyze", str(path), "--no-borders"])
    assert res.exit_code == 0, res.output
    assert f"phase margin: u1 and u2 none ({why})" in res.output
    assert " - deg" not in res.output and " -," not in res.output
