"""Synthetic overhead-camera scenes for tests and benchmarks (the paper's camera).

The paper's camera (Table 1): f 7.96 mm, kappa1 0.003946 1/mm^2, about 429 mm from the
floor, 320 x 240 pixels. The pixel pitch is not given; 0.015 mm (a 1/3-inch sensor read out
at 320 x 240) is assumed. The floor frame is right-handed with z up (towards the camera);
its origin is a corner of the workspace, not the point under the camera.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from wmr_opt.vision.model import Calibration
from wmr_opt.vision.sensor import CameraConstants

#: The paper's camera constants (pitch assumed, see the module docstring).
PAPER_CAMERA = CameraConstants(320, 320, 0.015, 0.015, 160.0, 120.0, 1.0,
                               width_px=320, height_px=240)
PAPER_F_MM = 7.96
PAPER_KAPPA1 = 0.003946
PAPER_DISTANCE_MM = 429.0


def overhead_camera(tilt_deg: float, azimuth_deg: float = 30.0,
                    distance_mm: float = PAPER_DISTANCE_MM,
                    target_mm: tuple[float, float] = (120.0, 90.0),
                    camera: CameraConstants = PAPER_CAMERA, f_mm: float = PAPER_F_MM,
                    kappa1_per_mm2: float = PAPER_KAPPA1) -> Calibration:
    """A camera above the floor looking at ``target_mm`` with the axis ``tilt_deg`` off vertical.

    Parameters
    ----------
    tilt_deg : float
        Angle between the optical axis and the floor's normal [deg].
    azimuth_deg : float
        Direction (in the floor plane) towards which the camera leans [deg].
    distance_mm : float
        Distance from the optical centre to ``target_mm`` along the axis [mm].
    target_mm : (float, float)
        Floor point on the optical axis [mm].
    camera : CameraConstants
        Sensor constants.
    f_mm, kappa1_per_mm2 : float
        Intrinsics of the true camera.

    Returns
    -------
    Calibration
        The true camera (no diagnostics).
    """
    t, a = math.radians(tilt_deg), math.radians(azimuth_deg)
    # looking straight down: camera x = floor x, camera y = -floor y, camera z = -floor z
    down = np.diag([1.0, -1.0, -1.0])
    # lean: rotate the camera about the floor axis perpendicular to the azimuth
    axis = np.array([-math.sin(a), math.cos(a), 0.0])
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    lean = np.eye(3) + math.sin(t) * K + (1 - math.cos(t)) * K @ K
    R = down @ lean.T
    target = np.array([target_mm[0], target_mm[1], 0.0])
    optical_axis_world = R.T @ np.array([0.0, 0.0, 1.0])
    centre = target - distance_mm * optical_axis_world
    T = -R @ centre
    return Calibration(camera, R, T, f_mm, kappa1_per_mm2, 0.0, camera.Cx_px, camera.Cy_px,
                       camera.sx)


def visible_grid(truth: Calibration, spacing_mm: float, margin_px: float = 8.0
                 ) -> np.ndarray:
    """Floor grid points (N, 3) at ``spacing_mm`` whose images fall inside the frame."""
    width = truth.camera.width_px or 2 * truth.Cx_px
    height = truth.camera.height_px or 2 * truth.Cy_px
    xs = np.arange(-400.0, 700.0, spacing_mm)
    gx, gy = np.meshgrid(xs, xs)
    world = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    cam = truth.world_to_camera(world)
    world = world[cam[:, 2] > 0]
    px = truth.world_to_pixel(world)
    ok = (np.isfinite(px).all(axis=1) & (px[:, 0] > margin_px) & (px[:, 1] > margin_px)
          & (px[:, 0] < width - margin_px) & (px[:, 1] < height - margin_px))
    return world[ok]


def opencv_floor_positions(world_mm: np.ndarray, pixels_px: np.ndarray,
                           test_pixels_px: np.ndarray,
                           camera: CameraConstants = PAPER_CAMERA) -> np.ndarray:
    """The rival baseline: OpenCV ``calibrateCamera`` on one view, then pixels -> floor.

    Centre fixed at the camera's nominal centre, one radial term (k1), no tangential
    distortion; the test pixels are undistorted and their rays cut the plane z = 0.

    Parameters
    ----------
    world_mm : numpy.ndarray
        Calibration points on the floor, shape (n, 3) [mm].
    pixels_px : numpy.ndarray
        Their image positions, shape (n, 2) [px].
    test_pixels_px : numpy.ndarray
        Pixels to localise, shape (m, 2) [px].
    camera : CameraConstants
        Image centre and size.

    Returns
    -------
    numpy.ndarray
        Floor positions of the test pixels, shape (m, 2) [mm].
    """
    K0 = np.array([[500.0, 0, camera.Cx_px], [0, 500.0, camera.Cy_px], [0, 0, 1]])
    flags = (cv2.CALIB_FIX_PRINCIPAL_POINT | cv2.CALIB_FIX_ASPECT_RATIO
             | cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3)
    size = (int(camera.width_px or 2 * camera.Cx_px), int(camera.height_px or 2 * camera.Cy_px))
    _, K, dist, rvecs, tvecs = cv2.calibrateCamera(
        [world_mm.astype(np.float32)], [pixels_px.astype(np.float32)], size, K0, None,
        flags=flags)
    und = cv2.undistortPoints(test_pixels_px.reshape(-1, 1, 2), K, dist).reshape(-1, 2)
    R, _ = cv2.Rodrigues(rvecs[0])
    centre = -R.T @ tvecs[0].ravel()
    ray = np.column_stack([und, np.ones(len(und))]) @ R
    s = -centre[2] / ray[:, 2]
    return centre[:2] + s[:, None] * ray[:, :2]


def rms_floor_error_mm(estimate_mm: np.ndarray, truth_mm: np.ndarray) -> float:
    """RMS distance [mm] between estimated (m, 2) and true (m, >= 2) floor positions."""
    return float(np.sqrt(np.mean(np.sum((estimate_mm - truth_mm[:, :2]) ** 2, axis=1))))
