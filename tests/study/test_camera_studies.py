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
