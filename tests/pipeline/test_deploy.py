"""The pipeline's deploy stage: wmr_gains.h from the tuned config and the HIL check."""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import numpy as np
import pytest

from wmr_opt.control.tuned import load_tuned
from wmr_opt.deploy.emulator import gain_set_hash
from wmr_opt.deploy.hil import run_hil
from wmr_opt.errors import ConfigError
from wmr_opt.pipeline.context import StageContext
from wmr_opt.pipeline.runner import run_pipeline
from wmr_opt.pipeline.spec import load_run_spec
from wmr_opt.pipeline.stages import deploy
from wmr_opt.report.html import format_value
from wmr_opt.report.run_layout import read_result, write_result
from wmr_opt.report.run_report import write_run_report
from wmr_opt.report.run_sections import deploy as deploy_section
from wmr_opt.report.run_sections.common import RunView
from wmr_opt.sim.scenario import load_scenario

SMOKE = Path(__file__).resolve().parents[2] / "studies" / "paper_smoke.toml"

#: HIL against simulation, largest position difference accepted [mm]: a tenth of the
#: tuned config's verified bound on the error (criteria.max_error_m = 1 cm). What the
#: deployment path adds to the simulated loop is small against it: encoder counts of
#: 10.5 um, Q5.10 torques (1 mN m), the board's 1 N m/ms slew on the first command and the
#: one-period prediction of the odometry (measured: 0.19 mm over 1 s at 5 ms).
TOLERANCE_MM = 1.0


@pytest.fixture(scope="module")
def run_out(tmp_path_factory):
    """paper_smoke's tune stage, then its deploy stage, into one OUT."""
    out = tmp_path_factory.mktemp("deploy_run")
    spec = load_run_spec(SMOKE)
    run_pipeline(spec, out, only=("tune",), show_progress=False)
    assert read_result(out, "tune")["data"]["tuned"] is not None
    run_pipeline(spec, out, only=("deploy",), show_progress=False)
    record = read_result(out, "deploy")
    assert record["status"] == "ran", record
    return out, record["data"]


def test_header_hash_is_the_tuned_configs(run_out):
    out, data = run_out
    tune = read_result(out, "tune")["data"]
    tuned = load_tuned(out / tune["tuned"])
    values = tuned.controller.parameter_vector(tuned.nominal, tuned.uncertainty)
    text = (out / data["header"]["file"]).read_text()
    expected = gain_set_hash(values)
    assert f"#define WMR_GAIN_HASH 0x{expected:08X}u" in text
    assert data["header"]["gain_hash"] == f"0x{expected:08X}" == data["link"]["board_gain_hash"]
    assert tuned.hash in text.splitlines()[0] and data["tuned_sha256"] == tuned.hash
    assert data["header"]["sha256"] == hashlib.sha256(text.encode()).hexdigest()
    assert data["header"]["compile"]["ok"] is True
    for row, value in zip(data["header"]["gains"], values, strict=True):
        macro = "WMR_GAIN_" + row["name"].upper()
        raw = int(re.search(rf"#define {macro} \((-?\d+)L?\)", text).group(1))
        frac = int(re.search(rf"#define {macro}_FRAC (\d+)", text).group(1))
        assert (raw, frac) == (row["raw"], row["frac_bits"]) and row["value"] == value
        assert row["rel_error"] <= 1e-3
    assert f"{round(tuned.controller.wheel_torque_limit_Nm * 1024)} /*" in text


def test_hil_tracks_the_simulation(run_out):
    out, data = run_out
    tr, link, loop = data["tracking"], data["link"], data["loop"]
    assert loop["verified_model"] == "camera" and loop["hil_model"].startswith("ideal")
    assert loop["hil_control_period_s"] == 0.005  # 1 ms is too short for 115200 baud
    assert tr["periods"] == round(loop["hil_duration_s"] / loop["hil_control_period_s"])
    # a real second run (the encoders' pose is not the simulated one), close to it
    assert 1e-3 < tr["max_position_difference_mm"] < TOLERANCE_MM
    assert data["checks"]["within_tolerance"] and data["passed"]
    # the same reference: the errors differ by at most the positions' difference
    for key in ("max_error_run_mm", "final_error_mm"):
        assert abs(tr["hil"][key] - tr["sim"][key]) <= tr["max_position_difference_mm"] + 1e-9
    assert tr["hil"]["peak_torque_Nm"] == pytest.approx(tr["sim"]["peak_torque_Nm"], abs=0.05)
    assert tr["max_position_difference_settled_mm"] <= tr["max_position_difference_mm"]
    # the reference column: the same loop simulated at the tuned 1 ms period
    assert tr["tuned_period_s"] == 0.001 and not tr["sim_tuned_period"]["diverged"]
    assert tr["sim_tuned_period"]["max_error_run_mm"] != tr["sim"]["max_error_run_mm"]
    # the stored series are the stage's numbers, and the simulation is the HIL scenario's
    series = np.load(out / data["series"])
    diff = np.hypot(series["hil_x_m"] - series["sim_x_m"], series["hil_y_m"] - series["sim_y_m"])
    assert 1e3 * diff.max() == pytest.approx(tr["max_position_difference_mm"], rel=1e-12)
    scenario = load_scenario(out / data["scenario_file"])
    sim = scenario.run(record=True)
    np.testing.assert_allclose(series["sim_x_m"], sim.trace.channels["x_m"][:, 0], rtol=1e-12)
    # lockstep: the stage's HIL run is what 'wmr-opt deploy hil SCENARIO --lockstep' gives
    again = run_hil(scenario, None, scenario_path=str(out / data["scenario_file"]),
                    lockstep=True)
    np.testing.assert_array_equal(again.series["x_m"], series["hil_x_m"])
    assert 1e3 * float(again.metrics["rms_error_m"][0]) == tr["hil"]["rms_error_mm"]
    # the link: nothing lost, the corrupted frames dropped and counted by the board
    assert link["lost"] == link["watchdog_trips"] == link["pc_bad_crc"] == 0
    assert link["handshake_ok"] and link["corrupted_sent"] == 2
    assert (link["board_bad_crc"], link["board_bad_length"]) == (1, 1)
    assert link["frames_sent"] == link["requests"] + 2
    assert link["frames_received_good"] == link["replies"] == link["requests"]
    assert 0 < link["rtt_median_ms"] <= link["rtt_p99_ms"] <= link["rtt_max_ms"]


def test_section_shows_the_stage_numbers(run_out):
    out, data = run_out
    section = deploy_section.section(RunView(out, {}))
    assert section["template"] == "run/deploy.html" and section["data"] == data
    cells = {r[0]: r[2:] for r in section["tracking"]["rows"]}
    hil, sim = data["tracking"]["hil"], data["tracking"]["sim"]
    tuned = data["tracking"]["sim_tuned_period"]
    assert cells["peak wheel torque"] == [hil["peak_torque_Nm"], sim["peak_torque_Nm"],
                                          hil["peak_torque_Nm"] - sim["peak_torque_Nm"],
                                          tuned["peak_torque_Nm"]]
    assert section["checks"]["rows"][0] == [deploy_section.CHECK_LABELS[
        "gain_hash_of_header_is_tuned"], True]
    assert cells["max |position HIL - simulation|"][2] == \
        data["tracking"]["max_position_difference_mm"]
    assert cells["max |position HIL - simulation| after settling"][2] == \
        data["tracking"]["max_position_difference_settled_mm"]
    link_cells = {r[0]: r[2] for r in section["link"]["rows"]}
    assert link_cells["round-trip time, p99"] == data["link"]["rtt_p99_ms"]
    assert link_cells["board: CRC errors (dropped, counted)"] == data["link"]["board_bad_crc"]
    assert [r[0] for r in section["gains"]["rows"]] == [g["name"] for g in
                                                        data["header"]["gains"]]
    assert section["excerpt"].splitlines()[5] == f"#define WMR_GAIN_HASH " \
                                                 f"{data['header']['gain_hash']}u"
    page = write_run_report(out).read_text()
    body = page[page.index('id="deploy"'):]
    for number in (data["tracking"]["max_position_difference_mm"], data["link"]["rtt_max_ms"],
                   hil["max_error_mm"], sim["rms_error_mm"]):
        assert f"<td>{format_value(number)}</td>" in body
    assert data["header"]["gain_hash"] in body and data["figure"] in body
    assert "The loop differs from the one verified" in body
    summary = (out / "summary.md").read_text()
    assert f"max position difference {data['tracking']['max_position_difference_mm']:.3g} mm" \
        in summary and "deployment check: all checks passed" in summary


@pytest.mark.parametrize(("tune", "why"), [
    ({"kind": "tune", "tuned": None, "candidate": "tune/study/candidate.toml"},
     "tuning found no verified config"),
    ({"skipped": "stage tune is not built yet"}, "the tune stage was skipped"),
])
def test_no_tuned_config_is_skipped_with_its_reason(tmp_path, tune, why):
    spec = load_run_spec(SMOKE)
    status = "skipped" if "skipped" in tune else "ran"
    write_result(tmp_path, "tune", {"stage": "tune", "key": "x", "status": status,
                                    "seconds": 0.0, "data": tune})
    run_pipeline(spec, tmp_path, only=("deploy",), show_progress=False)
    record = read_result(tmp_path, "deploy")
    assert record["status"] == "skipped" and why in record["data"]["skipped"]
    section = deploy_section.section(RunView(tmp_path, {}))
    assert section["template"] == "run/missing.html" and why in section["why"]
    assert why in section["summary"][0]


@pytest.mark.parametrize(("line", "key"), [
    ("hil_seconds = 1.0", "run.deploy.hil_seconds: unknown key"),
    ('tolerance_mm = "1 mm"',
     "run.deploy.tolerance_mm: expected a finite number [mm], got '1 mm'"),
    ("baud = true", "run.deploy.baud: expected an integer [bit/s], got True"),
])
def test_bad_deploy_key_names_it(tmp_path, line, key):
    path = tmp_path / "bad.toml"
    path.write_text(f'[run]\nextends = "{SMOKE}"\n\n[run.deploy]\n{line}\n')
    with pytest.raises(ConfigError, match=re.escape(key)):
        load_run_spec(path)


@pytest.mark.parametrize(("setting", "value", "message"), [
    ("hil_duration_s", -1.0, "run.deploy.hil_duration_s: expected > 0 s"),
    ("baud", 12345, "run.deploy.baud: expected one of"),
    ("hil_control_period_s", 0.002, "run.deploy.hil_control_period_s: expected whole "
                                    "milliseconds >= 5 ms"),
    ("hil_control_period_s", 0.0075, "run.deploy.hil_control_period_s: expected whole"),
    ("tolerance_mm", 0, "run.deploy.tolerance_mm: expected > 0 mm"),
])
def test_bad_deploy_value_names_its_key(run_out, tmp_path, setting, value, message):
    out, _ = run_out
    spec = load_run_spec(SMOKE)
    settings = {**spec.stages["deploy"], setting: value}
    ctx = StageContext(spec, "deploy", settings, out, tmp_path / "deploy",
                       {"tune": read_result(out, "tune")["data"]}, show_progress=False)
    ctx.folder.mkdir()
    with pytest.raises(ConfigError, match=re.escape(message)):
        deploy.run(ctx)
    assert not (ctx.folder / "wmr_gains.h").exists()  # refused before any work
