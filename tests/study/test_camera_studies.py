"""The shipped camera-loop studies: where the paper's gains stop meeting 1 cm, and why."""

from __future__ import annotations

import json
from pathlib import Path

from click.testing import CliRunner

from wmr_opt.cli import cli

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
