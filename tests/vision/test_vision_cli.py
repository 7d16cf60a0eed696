"""``wmr-opt calibrate`` and ``wmr-opt localize`` end to end."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from wmr_opt.cli import cli
from wmr_opt.vision.synthetic import overhead_camera, render_blob_frame, render_marker_frame

CAMERA_TOML = """Ncx = 576
Nfx = 576
dx_mm = 0.023
dy_mm = 0.023
Cx_px = 258.0
Cy_px = 204.0
sx = 1.0
width_px = 576
height_px = 384
"""

KEYS = {"f_mm", "kappa1_per_mm2", "T_mm", "R", "Rx_deg", "Ry_deg", "Rz_deg", "Cx_px",
        "Cy_px", "error", "warnings"}


@pytest.fixture()
def camera_file(tmp_path):
    path = tmp_path / "camera.toml"
    path.write_text(CAMERA_TOML)
    return path


def test_calibrate_points_json_and_localize(reference_data, camera_file, tmp_path):
    points = reference_data / "calibration" / "tsai" / "cc_cd.dat"
    cal_file = tmp_path / "cal.toml"
    report = tmp_path / "report"
    result = CliRunner().invoke(cli, ["calibrate", "--points", str(points), "--camera",
                                      str(camera_file), "--full", "--json", "--out",
                                      str(cal_file), "--report", str(report)])
    assert result.exit_code == 0, result.output
    out = json.loads(result.output)
    assert KEYS <= set(out)
    assert len(out["T_mm"]) == 3 and np.shape(out["R"]) == (3, 3)
    for kind in ("distorted", "undistorted"):
        assert set(out["error"][kind]) == {"mean_px", "std_px", "max_px", "rms_px"}
    assert out["error"]["distorted"]["rms_px"] <= 0.1102
    assert any("degenerate" in w for w in out["warnings"])
    assert (report / "residuals.png").stat().st_size > 10_000
    assert (report / "position_std.png").stat().st_size > 10_000
    assert "paper (Table 1)" in (report / "table1.md").read_text()

    # localise the calibration points' own pixels: back on the grid within ~0.1 mm
    data = np.loadtxt(points)
    pixels_file = tmp_path / "pixels.txt"
    np.savetxt(pixels_file, data[:10, 3:])
    result = CliRunner().invoke(cli, ["localize", "--calibration", str(cal_file), "--pixels",
                                      str(pixels_file), "--json"])
    assert result.exit_code == 0, result.output
    rows = json.loads(result.output)["points"]
    floor = np.array([[r["x_mm"], r["y_mm"]] for r in rows])
    assert np.abs(floor - data[:10, :2]).max() < 0.3
    assert all(0 < r["std_mm"] < 1.0 for r in rows)


def test_calibrate_basic_text_output(reference_data, camera_file):
    points = reference_data / "calibration" / "tsai" / "cc_cd.dat"
    result = CliRunner().invoke(cli, ["calibrate", "--points", str(points), "--camera",
                                      str(camera_file)])
    assert result.exit_code == 0, result.output
    assert "Tx = 152.194102  Ty = -70.609515" in result.output
    assert "Rx = 20.059182  Ry = 5.194842  Rz = 88.005639" in result.output


def test_calibrate_willson_stage2_json(reference_data, camera_file):
    points = reference_data / "calibration" / "tsai" / "cc_cd.dat"
    result = CliRunner().invoke(cli, ["calibrate", "--points", str(points), "--camera",
                                      str(camera_file), "--stage2-solver", "willson",
                                      "--json"])
    assert result.exit_code == 0, result.output
    out = json.loads(result.output)
    # Willson's ccal on cc_cd.dat: f 220.222296 mm, distorted max 0.370579 px
    assert out["f_mm"] == pytest.approx(220.222296, rel=1e-4)
    assert out["error"]["distorted"]["max_px"] == pytest.approx(0.370579, abs=1e-4)


def test_calibrate_images(reference_data):
    folder = reference_data / "calibration" / "opencv_left"
    result = CliRunner().invoke(cli, ["calibrate", "--images", str(folder), "--pattern", "9x6",
                                      "--square-mm", "25", "--kappa2", "--json"])
    assert result.exit_code == 0, result.output
    out = json.loads(result.output)
    assert out["overall"]["n_views"] == 13
    assert out["overall"]["median_rms_px"] <= 0.175
    # single-view focal lengths scatter around OpenCV's 13-view 536 px
    assert 500 < out["overall"]["median_f_px"] < 570


def test_localize_image(tmp_path):
    truth = overhead_camera(30.0)
    world = np.column_stack([np.mgrid[0:250:20, 0:200:20].reshape(2, -1).T,
                             np.zeros(130)])
    px = truth.world_to_pixel(world)
    inside = (px[:, 0] > 5) & (px[:, 0] < 315) & (px[:, 1] > 5) & (px[:, 1] < 235)
    rng = np.random.default_rng(5)
    data = np.column_stack([world[inside], px[inside] + rng.normal(0, 0.1, (inside.sum(), 2))])
    points = tmp_path / "points.txt"
    np.savetxt(points, data)
    camera = tmp_path / "cam.toml"
    camera.write_text("Ncx = 320\nNfx = 320\ndx_mm = 0.015\ndy_mm = 0.015\nCx_px = 160\n"
                      "Cy_px = 120\nsx = 1\nwidth_px = 320\nheight_px = 240\n")
    cal_file = tmp_path / "cal.toml"
    result = CliRunner().invoke(cli, ["calibrate", "--points", str(points), "--camera",
                                      str(camera), "--full", "--fixed-centre", "--out",
                                      str(cal_file)])
    assert result.exit_code == 0, result.output
    frame = tmp_path / "frame.png"
    cv2.imwrite(str(frame), render_marker_frame(truth, 120.0, 90.0, 0.6, height_mm=20.0))
    result = CliRunner().invoke(cli, ["localize", "--calibration", str(cal_file), "--image",
                                      str(frame), "--height-mm", "20", "--json"])
    assert result.exit_code == 0, result.output
    pose = json.loads(result.output)
    assert math.hypot(pose["x_mm"] - 120.0, pose["y_mm"] - 90.0) < 0.5
    assert abs(pose["heading_deg"] - math.degrees(0.6)) < 0.5
    assert pose["std_mm"] > 0

    # the same robot found by its two colour blobs (a PNG keeps the colours exact)
    blobs = tmp_path / "blobs.png"
    cv2.imwrite(str(blobs), render_blob_frame(truth, 120.0, 90.0, 0.6, height_mm=20.0))
    result = CliRunner().invoke(cli, ["localize", "--calibration", str(cal_file), "--image",
                                      str(blobs), "--blobs", "--height-mm", "20", "--json"])
    assert result.exit_code == 0, result.output
    pose = json.loads(result.output)
    assert pose["detector"] == "blobs"
    assert math.hypot(pose["x_mm"] - 120.0, pose["y_mm"] - 90.0) < 0.15
    assert abs(pose["heading_deg"] - math.degrees(0.6)) < 0.25
    assert pose["std_mm"] > 0


@pytest.mark.parametrize("args, message", [
    (["calibrate"], "exactly one"),
    (["calibrate", "--points", "nowhere.dat", "--camera", "nowhere.toml"], "does not exist"),
    (["localize", "--calibration", "nowhere.toml", "--pixels", "p.txt"], "does not exist"),
])
def test_errors_are_one_line_exit_2(args, message):
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 2
    assert message in result.output
    assert "Traceback" not in result.output


def test_too_few_points_json_error(tmp_path, camera_file):
    points = tmp_path / "few.txt"
    points.write_text("0 0 0 1 1\n10 0 0 2 1\n0 10 0 1 2\n10 10 0 2 2\n")
    result = CliRunner().invoke(cli, ["calibrate", "--points", str(points), "--camera",
                                      str(camera_file), "--json"])
    assert result.exit_code == 2
    err = json.loads(result.output)["error"]
    assert err["type"] == "CalibrationError" and "at least 5" in err["message"]


def test_unknown_camera_key(tmp_path, reference_data):
    camera = tmp_path / "cam.toml"
    camera.write_text(CAMERA_TOML + "focal = 3\n")
    points = reference_data / "calibration" / "tsai" / "cc_cd.dat"
    result = CliRunner().invoke(cli, ["calibrate", "--points", str(points), "--camera",
                                      str(camera)])
    assert result.exit_code == 2 and "unknown key" in result.output


def test_homography_calibration_file_round_trip(tmp_path):
    truth = overhead_camera(2.0)
    from wmr_opt.vision.synthetic import visible_grid

    world = visible_grid(truth, 20.0)
    rng = np.random.default_rng(8)
    pixels = truth.world_to_pixel(world) + rng.normal(0, 0.1, (len(world), 2))
    points = tmp_path / "points.txt"
    np.savetxt(points, np.column_stack([world, pixels]))
    camera = tmp_path / "cam.toml"
    camera.write_text("Ncx = 320\nNfx = 320\ndx_mm = 0.015\ndy_mm = 0.015\nCx_px = 160\n"
                      "Cy_px = 120\nsx = 1\nwidth_px = 320\nheight_px = 240\n")
    cal_file = tmp_path / "cal.toml"
    result = CliRunner().invoke(cli, ["calibrate", "--points", str(points), "--camera",
                                      str(camera), "--full", "--json", "--out", str(cal_file)])
    assert result.exit_code == 0, result.output
    out = json.loads(result.output)
    assert out["method"] == "homography" and out["f_mm"] is None
    assert "degenerate" in out["warnings"][0]
    probe = np.array([[100.0, 80.0], [150.0, 120.0]])
    pixels_file = tmp_path / "px.txt"
    np.savetxt(pixels_file, truth.world_to_pixel(np.column_stack([probe, np.zeros(2)])))
    result = CliRunner().invoke(cli, ["localize", "--calibration", str(cal_file), "--pixels",
                                      str(pixels_file), "--json"])
    assert result.exit_code == 0, result.output
    rows = json.loads(result.output)["points"]
    floor = np.array([[r["x_mm"], r["y_mm"]] for r in rows])
    assert np.abs(floor - probe).max() < 0.2
    result = CliRunner().invoke(cli, ["localize", "--calibration", str(cal_file), "--pixels",
                                      str(pixels_file), "--height-mm", "30"])
    assert result.exit_code == 2 and "height" in result.output


POINTS_OK = "# xw yw zw Xf Yf\n0 0 0 100 100\n\n10 0 0 120 100\n"


@pytest.mark.parametrize("tail, message", [
    ("10 10 0 120\n", "line 5: expected 5 columns (xw yw zw Xf Yf), got 4"),
    ("10 10 0 120 100 7\n", "line 5: expected 5 columns (xw yw zw Xf Yf), got 6"),
    ("10 10 0 120 x  # a comment\n", "line 5: column Yf is 'x', expected a number"),
    ("10 10 0 nan 100\n", "line 5: expected finite numbers, got 10 10 0 nan 100"),
])
def test_a_bad_points_line_is_named_by_its_line_number(tmp_path, camera_file, tail, message):
    points = tmp_path / "points.dat"
    points.write_text(POINTS_OK + tail)
    result = CliRunner().invoke(cli, ["calibrate", "--points", str(points), "--camera",
                                      str(camera_file)])
    assert result.exit_code == 2
    assert result.output.strip() == f"wmr-opt: error: points file {points}, {message}"
    assert "usecols" not in result.output


@pytest.mark.parametrize("text, message", [
    ("100 200\n300 x\n", "line 2: column Yf is 'x', expected a number"),
    ("100 200\n300 400 5\n", "line 2: expected 2 columns (Xf Yf), got 3"),
    ("# Xf Yf\n100 200\nnan 400\n", "line 3: expected finite numbers, got nan 400"),
    ("# nothing\n\n", "no rows (expected lines of Xf Yf)"),
])
def test_a_bad_pixels_line_is_named_by_its_line_number(reference_data, camera_file,
                                                       tmp_path, text, message):
    cal = tmp_path / "cal.toml"
    made = CliRunner().invoke(cli, ["calibrate", "--points", str(
        reference_data / "calibration" / "tsai" / "cc_cd.dat"), "--camera", str(camera_file),
        "--out", str(cal)])
    assert made.exit_code == 0, made.output
    pixels = tmp_path / "pixels.txt"
    pixels.write_text(text)
    result = CliRunner().invoke(cli, ["localize", "--calibration", str(cal), "--pixels",
                                      str(pixels)])
    assert result.exit_code == 2
    sep = ", " if message.startswith("line") else ": "
    assert result.output.strip() == f"wmr-opt: error: pixels file {pixels}{sep}{message}"
