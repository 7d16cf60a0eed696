"""Stage ``vision``: calibrate the paper's camera from its rendered view, localise the robot.

The stage runs through the real runner on ``studies/paper_smoke.toml`` (8 frames) with a
nominal run written here (a circle the size of the paper's, far outside the camera's view,
as the simulate stage's is); its section must show the stage's numbers.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from wmr_opt.errors import ConfigError
from wmr_opt.pipeline.context import StageContext, StageSkippedError
from wmr_opt.pipeline.runner import run_pipeline
from wmr_opt.pipeline.spec import load_run_spec
from wmr_opt.pipeline.stages import vision
from wmr_opt.report.html import render
from wmr_opt.report.run_layout import RUN_FILE, read_result, write_result
from wmr_opt.report.run_sections import vision as vision_section
from wmr_opt.report.run_sections.common import RunView
from wmr_opt.vision import stage_calibration
from wmr_opt.vision.detect import detect_robot_pose
from wmr_opt.vision.stage_pose import pose_from_corners
from wmr_opt.vision.stage_scenes import render_marker_roi
from wmr_opt.vision.synthetic import overhead_camera, render_marker_frame

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "studies" / "paper_smoke.toml"


def _write_nominal_run(out: Path) -> None:
    """A 20 s circle of radius 0.5 m about (0.4, 0.9) m as the simulate stage's ideal trace."""
    t = np.linspace(0.0, 20.0, 2001)
    a = 2 * np.pi * t / 20.0
    folder = out / "simulate" / "ideal"
    folder.mkdir(parents=True)
    np.savez_compressed(folder / "trace.npz", t_s=t, ch_x_m=0.4 + 0.5 * np.cos(a),
                        ch_y_m=0.9 + 0.5 * np.sin(a), ch_phi_rad=a + np.pi / 2)
    write_result(out, "simulate", {"stage": "simulate", "key": "written-by-the-test",
                                   "status": "ran", "seconds": 0.0,
                                   "data": {"ideal": {"trace": "simulate/ideal/trace.npz"}}})


@pytest.fixture(scope="module")
def run_out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("vision_run")
    _write_nominal_run(out)
    outcome = run_pipeline(load_run_spec(SMOKE), out, only=("vision",), show_progress=False)
    assert ("vision", "ran") in [(s, st) for s, st, _ in outcome.stages]
    return out


@pytest.fixture(scope="module")
def data(run_out: Path) -> dict:
    record = read_result(run_out, "vision")
    assert record["status"] == "ran"
    return record["data"]


def test_calibration_recovers_the_true_camera_within_its_sigma(data):
    rows = {r["name"]: r for r in data["parameters"]}
    assert set(rows) == {"f", "kappa1", "Tx", "Ty", "Tz", "Rx", "Ry", "Rz"}
    for name, r in rows.items():
        assert r["std"] > 0, name
        assert abs(r["ours"] - r["truth"]) < 3 * r["std"], (name, r)
    # the paper's geometry: f and Tz are nearly inseparable, so f's sigma is wide but finite
    assert data["calibration"]["corr_f_Tz"] > 0.99
    assert 0.05 < rows["f"]["std"] < 2.0
    assert data["calibration"]["tilt_deg"] == pytest.approx(10.6, abs=1.0)


def test_the_residual_is_the_added_noise(data):
    # 0.5 px per coordinate on top of the rendering's ~0.1 px: Euclidean RMS ~ 0.5 sqrt(2)
    cal = data["calibration"]
    assert cal["corners"] == 96
    assert cal["view_detection_rms_px"] < 0.2
    rms = data["image_errors"]["distorted"]["rms_px"]
    assert data["calibration_error_px"]["rms"] == rms
    assert 0.5 < rms < 0.8
    assert cal["residual_std_px"] == pytest.approx(0.5, rel=0.2)


def test_repeated_calibrations_confirm_the_stated_sigma(data):
    full = data["covariance_check"]["full"]
    assert full["repeats"] == 20
    for key in ("f_z_rms", "Tz_z_rms", "kappa1_z_rms", "floor_error_ratio_rms"):
        assert 0.6 < full[key] < 1.5, (key, full[key])


def test_table1_rows_for_the_claims_table(data):
    table1 = {r["quantity"]: r for r in data["table1"]}
    assert table1["f"]["paper"] == 7.96 and table1["kappa1"]["paper"] == 0.003946
    assert table1["distorted error mean"]["paper"] == pytest.approx(2.1565)
    assert table1["distorted error mean"]["ours"] == data["calibration_error_px"]["mean"]
    assert table1["undistorted error max"]["ours"] == data["image_errors"]["undistorted"][
        "max_px"]
    assert all(set(r) == {"quantity", "paper", "ours", "unit"} for r in data["table1"])


def test_localisation_is_accurate_and_consistent_with_the_prediction(data):
    loc = data["localisation"]
    frames = loc["frames"]
    assert len(frames) == 8
    mapping = loc["mapping"]
    assert 0 < mapping["scale"] < 1
    # the camera sees ~0.28 m x 0.21 m; the 1 m circle is wholly outside it until mapped
    assert mapping["view_size_mm"] == pytest.approx([278.0, 211.5], abs=5.0)
    assert mapping["unmapped_in_view_fraction"] == 0.0
    assert mapping["path_size_mm"] == pytest.approx([1000.0, 1000.0], abs=1.0)
    errors = np.array([f["position_error_mm"] for f in frames])
    assert loc["position_error_rms_mm"] == pytest.approx(math.sqrt(np.mean(errors ** 2)))
    assert loc["position_error_rms_mm"] < 0.5
    assert loc["heading_error_max_deg"] < 0.5
    # one calibration draw plus the detector's own error: within 3 times their combination
    predicted = math.hypot(loc["predicted_position_std_rms_mm"],
                           loc["detection_position_error_rms_mm"])
    assert loc["position_error_rms_mm"] < 3 * predicted
    for f in frames:
        err = math.hypot(f["x_mm"] - f["x_true_mm"], f["y_mm"] - f["y_true_mm"])
        assert err == pytest.approx(f["position_error_mm"])


def test_section_shows_the_stage_numbers(run_out, data):
    view = RunView(run_out, {"spec": {}, "stages": {}})
    s = vision_section.section(view)
    assert s["template"] == "run/vision.html"
    params = s["parameters"]["rows"]
    assert [r[3] for r in params] == [p["ours"] for p in data["parameters"]]
    assert [r[4] for r in params] == [p["std"] for p in data["parameters"]]
    loc = data["localisation"]
    shown = {r[0]: (r[2], r[3]) for r in s["localisation_table"]["rows"]}
    assert shown["position error, our calibration"] == (loc["position_error_rms_mm"],
                                                        loc["position_error_max_mm"])
    assert shown["heading error, our calibration"] == (loc["heading_error_rms_deg"],
                                                       loc["heading_error_max_deg"])
    assert [r[4] for r in s["frames"]["rows"]] == [f["position_error_mm"]
                                                    for f in loc["frames"]]
    text = "\n".join(s["summary"])
    f = next(p for p in data["parameters"] if p["name"] == "f")
    assert f"f = {f['ours']:.3f} ± {f['std']:.3f} mm" in text
    assert f"position error RMS {loc['position_error_rms_mm']:.3f} mm" in text
    for rel in [*s["figures"].values(), *s["files"].values()]:
        assert (run_out / rel).is_file(), rel


def test_page_renders_the_section(run_out, data):
    run = json.loads((run_out / RUN_FILE).read_text())
    s = vision_section.section(RunView(run_out, run))
    page = render("run/page.html", run=run, sections=[s], stages=[], spec_text="")
    assert "Calibration and localisation" in page
    assert f"{data['localisation']['position_error_rms_mm']:.4g}" in page
    for rel in data["figures"].values():
        assert f'src="{rel}"' in page


def test_roi_frame_is_the_full_render_and_pose_geometry_is_the_detectors():
    truth = overhead_camera(30.0)
    roi = render_marker_roi(truth, 120.0, 90.0, 0.6, side_mm=60.0, height_mm=20.0, seed=4)
    full = render_marker_frame(truth, 120.0, 90.0, 0.6, height_mm=20.0, seed=4)
    assert np.array_equal(roi, full)
    pose = detect_robot_pose(roi, truth, height_mm=20.0)
    mine = pose_from_corners(truth, pose.corners_px, 20.0)
    assert mine == pytest.approx([pose.x_mm, pose.y_mm, pose.heading_rad], abs=1e-9)


def _spec_with(tmp_path: Path, lines: str) -> Path:
    path = tmp_path / "spec.toml"
    path.write_text(f'[run]\nextends = "{SMOKE}"\n\n[run.vision]\n{lines}\n')
    return path


@pytest.mark.parametrize(("lines", "key"), [
    ("T_mm = [1.0, 2.0]", "run.vision.T_mm"),
    ("R_deg = [1.0, 2.0, \"x\"]", "run.vision.R_deg"),
    ("method = \"steepest\"", "run.vision.method"),
    ("frames = 0", "run.vision.frames"),
    ("frames = \"8\"", "run.vision.frames"),
    ("pixel_noise_px = -0.5", "run.vision.pixel_noise_px"),
    ("f_mm = 0.0", "run.vision.f_mm"),
    ("repeats = -1", "run.vision.repeats"),
    ("T_mm = [0.0, 0.0, -400.0]", "run.vision.T_mm"),
    ("camera = \"no_such_camera.toml\"", "run.vision.camera"),
    ("pixel_nosie_px = 0.5", "run.vision.pixel_nosie_px"),
])
def test_bad_settings_name_the_key(tmp_path, lines, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        spec = load_run_spec(_spec_with(tmp_path, lines), scale="default")
        stage_calibration.read_settings(spec.stages["vision"])


def test_a_marker_too_large_for_the_view_names_the_key(tmp_path):
    spec = load_run_spec(_spec_with(tmp_path, "marker_side_mm = 300.0\nrepeats = 0"))
    out = tmp_path / "out"
    _write_nominal_run(out)
    ctx = StageContext(spec, "vision", spec.stages["vision"], out, out / "vision",
                       {"simulate": {"ideal": {"trace": "simulate/ideal/trace.npz"}}})
    ctx.folder.mkdir(parents=True)
    with pytest.raises(ConfigError, match=r"run\.vision\.marker_side_mm"):
        vision.run(ctx)


def test_skipped_without_a_nominal_run(tmp_path):
    spec = load_run_spec(SMOKE)
    ctx = StageContext(spec, "vision", spec.stages["vision"], tmp_path, tmp_path / "vision",
                       {"simulate": {"skipped": "no"}})
    with pytest.raises(StageSkippedError, match="no nominal run"):
        vision.run(ctx)


def test_result_is_plain_json(run_out):
    text = (run_out / "vision" / "result.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text)["data"]["files"]["calibration"] == "vision/calibration.toml"


def test_a_camera_file_with_f_holds_f_and_the_section_still_renders(tmp_path):
    camera = tmp_path / "camera_f.toml"
    camera.write_text((ROOT / "studies" / "cameras" / "paper_usb.toml").read_text()
                      + "f_mm = 7.96\n")
    spec = load_run_spec(_spec_with(tmp_path, f'camera = "{camera}"\nrepeats = 2\n'
                                              'frames = 2'), scale="default")
    out = tmp_path / "out"
    _write_nominal_run(out)
    run_pipeline(spec, out, only=("vision",), show_progress=False)
    data = read_result(out, "vision")["data"]
    f = next(p for p in data["parameters"] if p["name"] == "f")
    assert data["calibration"]["method"] == "fixed-f"
    assert (f["ours"], f["std"], f["error_sigma"]) == (7.96, 0.0, None)
    assert data["covariance_check"]["full"]["f_z_rms"] is None
    run = json.loads((out / RUN_FILE).read_text())
    s = vision_section.section(RunView(out, run))
    assert "f held fixed" in s["summary"][0]
    page = render("run/page.html", run=run, sections=[s], stages=[], spec_text="")
    assert "The camera file gives f" in page and "None" not in page


def test_the_stage_keys_are_declared_once():
    """The run spec reads ``run.vision`` by the vision layer's own declaration."""
    from wmr_opt.pipeline.registry import stage_def
    from wmr_opt.vision.stage_keys import VisionStageKeys

    assert stage_def("vision").keys is VisionStageKeys
    assert stage_calibration.VisionStageKeys is VisionStageKeys


@pytest.mark.parametrize(("lines", "message"), [
    ("repeats = 1001", "run.vision.repeats: expected an integer in [0, 1000], got 1001"),
    ("frames = 0", "run.vision.frames: expected an integer in [1, 1000], got 0"),
    ("T_mm = [1.0, 2.0]", "run.vision.T_mm: expected a list of 3 finite numbers [mm], got "
                          "[1.0, 2.0]"),
    ("pixel_noise_px = -0.5", "run.vision.pixel_noise_px: expected a finite number [px] "
                              ">= 0, got -0.5"),
])
def test_bad_settings_get_the_config_readers_words(tmp_path, lines, message):
    with pytest.raises(ConfigError) as info:  # the run spec's reader, at load time
        load_run_spec(_spec_with(tmp_path, lines), scale="default")
    assert str(info.value).endswith(message)
