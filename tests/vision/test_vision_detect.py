"""OpenCV detection: chessboard views one at a time, and the robot's ArUco pose."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from wmr_opt.errors import CalibrationError
from wmr_opt.vision.detect import (
    BLUE,
    RED,
    detect_blob_pose,
    detect_robot_pose,
    find_chessboard,
    read_grey,
)
from wmr_opt.vision.localize import pixel_to_floor
from wmr_opt.vision.sensor import CameraConstants
from wmr_opt.vision.synthetic import (
    PAPER_CAMERA,
    overhead_camera,
    render_blob_frame,
    render_marker_frame,
    visible_grid,
)
from wmr_opt.vision.tsai import calibrate

#: OpenCV's left*.jpg camera: the pixel pitch is arbitrary (the images do not fix it).
LEFT_CAMERA = CameraConstants(640, 640, 0.006, 0.006, 320.0, 240.0, 1.0, width_px=640,
                              height_px=480)
#: Stated bounds of the ArUco pose on rendered frames.
POSITION_BOUND_MM = 0.5
HEADING_BOUND_DEG = 0.5
#: Stated bounds of the two-blob pose (discs 50 mm apart) on rendered frames; measured
#: maxima over these frames: 0.018 mm / 0.034 deg (tilt 30) and 0.027 mm / 0.043 deg (tilt 2)
#: with blur 0.8 px and noise 3, 0.060 mm / 0.107 deg with blur 1.5 px, noise 8, 7 mm discs.
BLOB_POSITION_BOUND_MM = 0.15
BLOB_HEADING_BOUND_DEG = 0.25


@pytest.fixture(scope="module")
def left_views(reference_data):
    paths = sorted((reference_data / "calibration" / "opencv_left").glob("left*.jpg"))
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


@pytest.fixture(scope="module", params=[(30.0, 25.0), (2.0, 0.0)], ids=["tilt30", "tilt2"])
def blob_scene(request):
    tilt_deg, height_mm = request.param
    truth = overhead_camera(tilt_deg)
    world = visible_grid(truth, 20.0)
    rng = np.random.default_rng(11)
    pixels = truth.world_to_pixel(world) + rng.normal(0, 0.15, (len(world), 2))
    cal = calibrate(world, pixels, PAPER_CAMERA, full=True, free_centre=False)
    return truth, cal, height_mm, rng


@pytest.mark.parametrize("blur, noise, radius", [(0.8, 3.0, 10.0), (1.5, 8.0, 7.0)])
def test_blob_pose_on_rendered_frames(blob_scene, blur, noise, radius):
    """Red front and blue rear disc, rendered through the true camera with blur and noise."""
    truth, cal, height_mm, rng = blob_scene
    for k in range(6):
        x, y = rng.uniform(85, 155), rng.uniform(65, 115)
        heading = rng.uniform(-math.pi, math.pi)
        frame = render_blob_frame(truth, x, y, heading, height_mm=height_mm, radius_mm=radius,
                                  blur_sigma_px=blur, noise_std=noise, seed=k)
        assert frame.shape == (240, 320, 3)
        pose = detect_blob_pose(frame, cal, height_mm=height_mm)
        assert math.hypot(pose.x_mm - x, pose.y_mm - y) < BLOB_POSITION_BOUND_MM
        wrapped = (pose.heading_rad - heading + math.pi) % (2 * math.pi) - math.pi
        assert abs(math.degrees(wrapped)) < BLOB_HEADING_BOUND_DEG
        assert np.linalg.norm(pose.front_mm - pose.rear_mm) == pytest.approx(50.0, abs=0.3)


def test_blob_centre_is_measured_on_the_floor_not_in_the_image():
    """At 30 deg tilt the projected image centroid is off by perspective; ours is not."""
    truth = overhead_camera(30.0)
    errors_floor, errors_image = [], []
    for k, (x, y) in enumerate([(90.0, 70.0), (150.0, 110.0), (120.0, 90.0)]):
        frame = render_blob_frame(truth, x, y, 0.3 * k, height_mm=25.0, radius_mm=12.0,
                                  noise_std=0.0, seed=k)
        pose = detect_blob_pose(frame, truth, height_mm=25.0)
        errors_floor.append(math.hypot(pose.x_mm - x, pose.y_mm - y))
        mid = pixel_to_floor(truth, np.array([pose.front_px, pose.rear_px]), 25.0).mean(axis=0)
        errors_image.append(math.hypot(mid[0] - x, mid[1] - y))
    assert max(errors_floor) < 0.03
    assert max(errors_image) > 3 * max(errors_floor)


def test_blob_pose_ignores_a_small_distractor_and_reports_a_missing_blob():
    truth = overhead_camera(30.0)
    frame = render_blob_frame(truth, 120.0, 90.0, 1.0, noise_std=2.0)
    speck = frame.copy()
    speck[20:23, 30:33] = (30, 30, 220)  # a 3x3 red speck far from the robot
    pose = detect_blob_pose(speck, truth)
    assert math.hypot(pose.x_mm - 120.0, pose.y_mm - 90.0) < BLOB_POSITION_BOUND_MM
    no_blue = render_blob_frame(truth, 120.0, 90.0, 1.0, rear_bgr=(45, 45, 45))
    with pytest.raises(CalibrationError, match="rear .*not found"):
        detect_blob_pose(no_blue, truth)
    with pytest.raises(CalibrationError, match="colour"):
        detect_blob_pose(frame[:, :, 0], truth)
    # swapping the colour classes turns the robot round
    flipped = detect_blob_pose(frame, truth, front=BLUE, rear=RED)
    wrapped = (flipped.heading_rad - 1.0) % (2 * math.pi) - math.pi
    assert abs(wrapped) < math.radians(BLOB_HEADING_BOUND_DEG)
