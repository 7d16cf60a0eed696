"""OpenCV detection: chessboard views one at a time, and the robot's ArUco pose."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from wmr_opt.errors import CalibrationError
from wmr_opt.vision.detect import detect_robot_pose, find_chessboard, read_grey, render_marker_frame
from wmr_opt.vision.sensor import CameraConstants
from wmr_opt.vision.synthetic import PAPER_CAMERA, overhead_camera, visible_grid
from wmr_opt.vision.tsai import calibrate

#: OpenCV's left*.jpg camera: the pixel pitch is arbitrary (the images do not fix it).
LEFT_CAMERA = CameraConstants(640, 640, 0.006, 0.006, 320.0, 240.0, 1.0, width_px=640,
                              height_px=480)
#: Stated bounds of the ArUco pose on rendered frames.
POSITION_BOUND_MM = 0.5
HEADING_BOUND_DEG = 0.5


@pytest.fixture(scope="module")
def left_views(shared_data):
    paths = sorted((shared_data / "calibration" / "opencv_left").glob("left*.jpg"))
    views = []
    for path in paths:
        found = find_chessboard(read_grey(path), (9, 6), 25.0)
        assert found is not None, path.name
        views.append(found)
    return views


def test_all_thirteen_boards_found(left_views):
    assert len(left_views) == 13
    for world, pixels in left_views:
        assert world.shape == (54, 3) and pixels.shape == (54, 2)


def test_one_view_at_a_time_median_rms(left_views):
    ours, rival = [], []
    for world, pixels in left_views:
        cal = calibrate(world, pixels, LEFT_CAMERA, full=True, kappa2=True, fallback=False)
        ours.append(cal.error_stats(world, pixels)[0].rms_px)
        K0 = np.array([[530.0, 0, 320], [0, 530.0, 240], [0, 0, 1]])
        flags = (cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_FIX_ASPECT_RATIO
                 | cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3)
        rms, *_ = cv2.calibrateCamera([world.astype(np.float32)],
                                      [pixels.astype(np.float32).reshape(-1, 1, 2)],
                                      (640, 480), K0, None, flags=flags)
        rival.append(rms)
    assert np.median(ours) <= 0.175
    # the same single view through OpenCV's model (k1, k2, centre free): we match it
    np.testing.assert_array_less(ours, 1.01 * np.asarray(rival))


@pytest.mark.parametrize("tilt_deg, height_mm", [(30.0, 25.0), (2.0, 0.0)])
def test_aruco_pose_on_rendered_frames(tilt_deg, height_mm):
    truth = overhead_camera(tilt_deg)
    world = visible_grid(truth, 20.0)
    rng = np.random.default_rng(11)
    pixels = truth.world_to_pixel(world) + rng.normal(0, 0.15, (len(world), 2))
    cal = calibrate(world, pixels, PAPER_CAMERA, full=True, free_centre=False)
    for k in range(5):
        x, y = rng.uniform(85, 155), rng.uniform(65, 115)
        heading = rng.uniform(-math.pi, math.pi)
        frame = render_marker_frame(truth, x, y, heading, height_mm=height_mm,
                                    blur_sigma_px=0.8, noise_std=3.0, seed=k)
        pose = detect_robot_pose(frame, cal, marker_id=0, height_mm=height_mm)
        assert math.hypot(pose.x_mm - x, pose.y_mm - y) < POSITION_BOUND_MM
        wrapped = (pose.heading_rad - heading + math.pi) % (2 * math.pi) - math.pi
        assert abs(math.degrees(wrapped)) < HEADING_BOUND_DEG


def test_missing_marker_is_an_error():
    truth = overhead_camera(30.0)
    blank = np.full((240, 320), 128, np.uint8)
    with pytest.raises(CalibrationError, match="not found"):
        detect_robot_pose(blank, truth)


def test_unreadable_image_is_an_error(tmp_path):
    with pytest.raises(CalibrationError, match="cannot read"):
        read_grey(tmp_path / "nothing.png")
