"""The shipped camera-loop studies: where the paper's gains stop meeting 1 cm, and why."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from wmr_opt.cli import cli
from wmr_opt.study.runner import run_study
from wmr_opt.study.spec import spec_from_dict
from wmr_opt.study.store import StudyStore

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def test_camera_loop_smoke_shows_which_settings_keep_the_paper_gains_within_1_cm(tmp_path):
    out = tmp_path / "camera"
    res = CliRunner().invoke(cli, ["study", "run", str(STUDIES / "camera_loop_smoke.toml"),
                                   "--out", str(out)])
    assert res.exit_code == 0, res.output
    table = json.loads((out / "summary.json").read_text())["sweep"]["conditions"]["table"]
    rows = {(r["conditions"]["estimator"], float(r["conditions"]["measurement.camera_rate_hz"]),
             float(r["conditions"]["measurement.latency_s"])): r["criteria"] for r in table}
    assert len(rows) == 8
    # the naive estimator loses 1 cm at 15 Hz, and at 60 Hz once 40 ms of latency come in
    assert rows[("differentiate", 15.0, 0.0)]["t_settle_1cm_s"] == 0
    assert rows[("differentiate", 60.0, 0.0)]["t_settle_1cm_s"] == 1
    assert rows[("differentiate", 60.0, 0.04)]["t_settle_1cm_s"] == 0
    # the EKF with prediction keeps it everywhere
    assert all(rows[("ekf + predict", rate, lat)]["t_settle_1cm_s"] == 1
               for rate in (15.0, 60.0) for lat in (0.0, 0.04))
    page = (out / "report" / "index.html").read_text()
    assert "Scenario conditions" in page and "ekf + predict" in page
    assert "measurement.latency_s" in page
    again = CliRunner().invoke(cli, ["study", "run", str(STUDIES / "camera_loop_smoke.toml"),
                                     "--out", str(out)])
    assert again.exit_code == 0 and "0 computed this run" in again.output


def test_a_config_tuned_in_the_camera_loop_records_it_and_is_refused_elsewhere(tmp_path):
    import tomllib

    from wmr_opt.config import dump_toml

    doc = tomllib.loads((STUDIES / "tune_camera.toml").read_text())
    doc["study"]["scenario"] = str(STUDIES / "paper.toml")
    doc["scenario"]["simulation"] = {"duration_s": 4.0, "rms_after_s": 3.0}
    doc["sweep"].update(gamma=[5.0], rho=[7.5], eta=[3.0], boundary_layer=[[0.02, 0.05]])
    doc["tune"].update(refine_evaluations=2, max_failure_probability=0.1)
    doc["tune"].pop("max_torque_variation_Nm_per_s")
    spec = tmp_path / "tune.toml"
    spec.write_text(dump_toml(doc))
    out = tmp_path / "out"
    res = CliRunner().invoke(cli, ["study", "run", str(spec), "--out", str(out), "--quiet",
                                   "--no-report"])
    assert res.exit_code == 0, res.output
    tuned = tomllib.loads((out / "tuned.toml").read_text())
    loop = tuned["verification"]["verified_under"]["measurement"]
    assert loop["model"] == "camera" and loop["camera_rate_hz"] == 30.0
    assert loop["latency_s"] == 0.06 and loop["estimator"] == "ekf" and loop["predict"]
    assert loop["tables"]["measurement"]["position_noise_mm"] == 1.45
    assert loop["position_noise_rms_mm"] == 1.45 and loop["noise_map_in_view"] == 1.0
    assert tuned["verification"]["montecarlo"]["samples"] >= 29
    # the ideal-loop scenario is another loop: refused without --other-box
    ideal = CliRunner().invoke(cli, ["simulate", str(STUDIES / "paper.toml"), "--controller",
                                     str(out / "tuned.toml"), "--json"])
    assert ideal.exit_code == 2 and "camera loop" in ideal.output and "--other-box" in \
        ideal.output
    forced = CliRunner().invoke(cli, ["simulate", str(STUDIES / "paper.toml"), "--controller",
                                      str(out / "tuned.toml"), "--other-box", "--json"])
    assert forced.exit_code == 0, forced.output


#: Worst maximum tracking error [m] at the 64 box vertices, paper gains, boundary layer
#: (0.1, 0.3), 3 s, a 25 Hz camera without noise and without encoders, by (estimator,
#: latency [s]), as the code before the EKF's clones gave it (main at a5ac9f1), and how much
#: worse a run may be (the clones fuse about another linearisation).
#:
#: The EKF without prediction is not pinned, at either latency: that loop is unstable, and
#: its worst error is a chaotic outcome of the rounding, not a property of the code. At
#: 44 ms it was 0.357 m at d9dcf29, and 0.824 m with gamma one ulp above 5; with the
#: generated code's own sine (issue 14) 0.580 m and 0.672 m. At 40 ms, main at b881dc8 gave
#: 0.1227, 0.1247, 0.3400, 0.2836 and 0.1241 m with gamma 0 to 4 ulp above 5 (it was pinned
#: at 0.12386 m within 0.1 %); the law in two passes (issue 14) gives 0.1379, 1.2445,
#: 0.1237, 0.1241 and 0.1226 m. :func:`test_the_ekf_without_prediction_loses_track` checks
#: what is robust about it.
_VERTICES_BEFORE = {("ekf + predict", "0.04"): (0.00737, 1.02),
                    ("ekf + predict", "0.044"): (0.00766, 1.02)}


@pytest.fixture(scope="module")
def noiseless_vertices(tmp_path_factory) -> dict:
    """Worst max error by (estimator, latency) of the sweep of :data:`_VERTICES_BEFORE`."""
    out = tmp_path_factory.mktemp("noiseless")
    spec = spec_from_dict({
        "study": {"kind": "sweep", "scenario": str(STUDIES / "paper.toml")},
        "scenario": {"simulation": {"duration_s": 3.0, "rms_after_s": 2.0},
                     "measurement": {"camera_rate_hz": 25.0}},
        "sweep": {"gamma": [5.0], "boundary_layer": [[0.1, 0.3]],
                  "measurement.latency_s": [0.04, 0.044],
                  "axes": {"estimator": {
                      "values": [{"estimator.kind": "ekf"},
                                 {"estimator": {"kind": "ekf", "predict": True}}],
                      "labels": ["ekf", "ekf + predict"]}}},
        "criteria": {"max_error_m": 0.001}})
    run_study(spec, out, workers=0, show_progress=False)
    with StudyStore(out) as st:
        return {(r.params["conditions"]["estimator"],
                 r.params["conditions"]["measurement.latency_s"]):
                r.result["summary"]["worst"]["max_error_m"]
                for r in st.points() if r.status == "done"}


@pytest.mark.parametrize("case", sorted(_VERTICES_BEFORE))
def test_the_vertices_with_a_noiseless_camera_track_as_before_the_clones(noiseless_vertices,
                                                                         case):
    before, margin = _VERTICES_BEFORE[case]
    assert noiseless_vertices[case] <= margin * before


@pytest.mark.parametrize("latency", ["0.04", "0.044"])
def test_the_ekf_without_prediction_loses_track(noiseless_vertices, latency):
    """Unstable without prediction (decimetres within 3 s); the prediction holds 1 cm."""
    assert noiseless_vertices[("ekf", latency)] > 0.1
    assert noiseless_vertices[("ekf + predict", latency)] < 0.01
