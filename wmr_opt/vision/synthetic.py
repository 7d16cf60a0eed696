"""Synthetic overhead-camera scenes and frames for tests and benchmarks (the paper's camera).

The paper's camera (Table 1): f 7.96 mm, kappa1 0.003946 1/mm^2, about 429 mm from the
floor, 320 x 240 pixels. The pixel pitch is not given; 0.015 mm (a 1/3-inch sensor read out
at 320 x 240) is assumed. The floor frame is right-handed with z up (towards the camera);
its origin is a corner of the workspace, not the point under the camera.

:func:`render_marker_frame` and :func:`render_blob_frame` draw camera frames of the robot's
ArUco marker and of its two colour discs at a known pose through a calibrated model, with
blur and noise, for the detectors of :mod:`wmr_opt.vision.detect`.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from wmr_opt.vision.detect import ARUCO_DICTIONARY
from wmr_opt.vision.localize import AnyCalibration, pixel_to_floor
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


def supersampled_floor(calibration: AnyCalibration, size_px: tuple[int, int],
                       supersample: int, height_mm: float) -> np.ndarray:
    """Floor points of ``supersample^2`` sub-pixel samples of every pixel of a frame.

    Parameters
    ----------
    calibration : Calibration or HomographyCalibration
        Camera that "takes" the frame.
    size_px : (int, int)
        Image width and height [px].
    supersample : int
        Samples per pixel side, at the centres of a regular sub-grid.
    height_mm : float
        Height of the plane the samples are back-projected to [mm].

    Returns
    -------
    ndarray, shape (height * width * supersample^2, 2)
        Floor points [mm], row by row of the image, then the samples of each pixel (NaN
        where a ray misses the plane).
    """
    width, height = size_px
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    u, v = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    su = (u[..., None, None] + offsets[None, None, None, :]).repeat(supersample, axis=2)
    sv = (v[..., None, None] + offsets[None, None, :, None]).repeat(supersample, axis=3)
    return pixel_to_floor(calibration, np.column_stack([su.ravel(), sv.ravel()]), height_mm)


def finish_frame(value: np.ndarray, size_px: tuple[int, int], supersample: int,
                 blur_sigma_px: float, noise_std: float, seed: int) -> np.ndarray:
    """Average the samples of each pixel, blur, add noise and quantise to 8 bits.

    Parameters
    ----------
    value : ndarray, shape (height * width * supersample^2,) or (..., 3)
        Grey level (or BGR) of every sample, in the order of :func:`supersampled_floor`.
    size_px : (int, int)
        Image width and height [px].
    supersample : int
        Samples per pixel side.
    blur_sigma_px : float
        Gaussian blur [px] (0: none).
    noise_std : float
        Additive Gaussian noise [grey levels], independent per pixel and channel.
    seed : int
        Seed of the noise.

    Returns
    -------
    ndarray, shape (height, width) or (height, width, 3), uint8
    """
    width, height = size_px
    img = value.reshape(height, width, supersample * supersample, *value.shape[1:]).mean(
        axis=2)
    if blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma_px)
    rng = np.random.default_rng(seed)
    img = img + rng.normal(0.0, noise_std, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def marker_bitmap(marker_id: int, cells: int = 6) -> np.ndarray:
    """The ArUco marker as a ``cells x cells`` array of 0/1 (border included)."""
    dictionary = cv2.aruco.getPredefinedDictionary(ARUCO_DICTIONARY)
    return (cv2.aruco.generateImageMarker(dictionary, marker_id, cells) > 127).astype(float)


def render_marker_frame(calibration: AnyCalibration, x_mm: float, y_mm: float,
                        heading_rad: float, *, marker_id: int = 0, side_mm: float = 60.0,
                        height_mm: float = 0.0, size_px: tuple[int, int] = (320, 240),
                        blur_sigma_px: float = 0.7, noise_std: float = 2.0,
                        supersample: int = 4, seed: int = 0) -> np.ndarray:
    """Synthetic 8-bit frame of the robot's marker seen by ``calibration``.

    The marker (black cells on white, with a white quiet zone of one cell) lies in the
    plane ``zw = height_mm`` centred on ``(x_mm, y_mm)``, its x axis at ``heading_rad``;
    the floor is mid grey. Each pixel is supersampled ``supersample^2`` times through the
    camera model (distortion included), then Gaussian blur and noise are added.

    Parameters
    ----------
    calibration : Calibration or HomographyCalibration
        Camera that "takes" the frame.
    x_mm, y_mm, heading_rad : float
        Marker pose on the floor.
    marker_id : int
        Id of the marker in :data:`ARUCO_DICTIONARY`.
    side_mm : float
        Side of the marker's black square [mm].
    height_mm : float
        Height of the marker above the floor [mm].
    size_px : (int, int)
        Image width and height [px].
    blur_sigma_px : float
        Gaussian blur [px].
    noise_std : float
        Additive Gaussian noise [grey levels].
    supersample : int
        Samples per pixel side (anti-aliasing).
    seed : int
        Seed of the noise.

    Returns
    -------
    ndarray, shape (height, width), uint8
    """
    bitmap = marker_bitmap(marker_id)
    cells = bitmap.shape[0]
    floor = supersampled_floor(calibration, size_px, supersample, height_mm)
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    dx, dy = floor[:, 0] - x_mm, floor[:, 1] - y_mm
    # marker frame: a along the marker's x axis, b along its y axis; image rows of the
    # bitmap run along -b (row 0 is the marker's "top", corner 0 -> 1 along +a)
    a = c * dx + s * dy
    b = -s * dx + c * dy
    cell_mm = side_mm / cells
    col = np.floor((a + side_mm / 2) / cell_mm).astype(int)
    row = np.floor((side_mm / 2 - b) / cell_mm).astype(int)
    inside = (col >= 0) & (col < cells) & (row >= 0) & (row < cells)
    quiet = (np.abs(a) < side_mm / 2 + cell_mm) & (np.abs(b) < side_mm / 2 + cell_mm)
    value = np.full(a.shape, 128.0)
    value[quiet] = 255.0
    value[inside] = 255.0 * bitmap[row[inside], col[inside]]
    value[~np.isfinite(a)] = 128.0
    return finish_frame(value, size_px, supersample, blur_sigma_px, noise_std, seed)


def render_blob_frame(calibration: AnyCalibration, x_mm: float, y_mm: float,
                      heading_rad: float, *, separation_mm: float = 50.0,
                      radius_mm: float = 10.0, plate_radius_mm: float = 45.0,
                      height_mm: float = 0.0, front_bgr: tuple[int, int, int] = (30, 30, 220),
                      rear_bgr: tuple[int, int, int] = (200, 60, 20),
                      size_px: tuple[int, int] = (320, 240), blur_sigma_px: float = 0.7,
                      noise_std: float = 2.0, supersample: int = 4, seed: int = 0
                      ) -> np.ndarray:
    """Synthetic BGR frame of the robot's two colour discs seen by ``calibration``.

    A dark grey top plate (radius ``plate_radius_mm``) in the plane ``zw = height_mm``
    carries two discs of radius ``radius_mm``, ``separation_mm`` apart along the heading,
    their midpoint at ``(x_mm, y_mm)``: ``front_bgr`` ahead, ``rear_bgr`` behind; the floor
    is mid grey. Pixels are supersampled through the camera model (distortion included),
    then blurred and given independent Gaussian noise per channel.

    Parameters
    ----------
    calibration : Calibration or HomographyCalibration
        Camera that "takes" the frame.
    x_mm, y_mm, heading_rad : float
        Pose of the blob pair (midpoint, direction rear -> front).
    separation_mm, radius_mm, plate_radius_mm : float
        Distance between the disc centres, disc radius, plate radius [mm].
    height_mm : float
        Height of the plate above the floor [mm].
    front_bgr, rear_bgr : tuple of int
        Disc colours (B, G, R).
    size_px : (int, int)
        Image width and height [px].
    blur_sigma_px : float
        Gaussian blur [px].
    noise_std : float
        Additive Gaussian noise per channel [grey levels].
    supersample : int
        Samples per pixel side.
    seed : int
        Seed of the noise.

    Returns
    -------
    ndarray, shape (height, width, 3), uint8
    """
    floor = supersampled_floor(calibration, size_px, supersample, height_mm)
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    half = 0.5 * separation_mm
    value = np.full((floor.shape[0], 3), 128.0)
    value[np.hypot(floor[:, 0] - x_mm, floor[:, 1] - y_mm) < plate_radius_mm] = 45.0
    for sign, bgr in ((1.0, front_bgr), (-1.0, rear_bgr)):
        cx, cy = x_mm + sign * half * c, y_mm + sign * half * s
        value[np.hypot(floor[:, 0] - cx, floor[:, 1] - cy) < radius_mm] = bgr
    value[~np.isfinite(floor).all(axis=1)] = 128.0
    return finish_frame(value, size_px, supersample, blur_sigma_px, noise_std, seed)
