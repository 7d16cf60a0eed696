"""Detection with OpenCV: chessboard corners for calibration, the robot's ArUco pose.

* :func:`find_chessboard` - ``cv2.findChessboardCorners`` plus ``cv2.cornerSubPix``;
* :func:`detect_robot_pose` - the robot's floor position and heading from one ArUco
  marker on top of it, through the calibrated camera (:mod:`wmr_opt.vision.localize`);
* :func:`render_marker_frame` - a synthetic camera frame of a marker at a known pose,
  drawn through a calibrated model, with blur and noise (for tests and benchmarks).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from wmr_opt.errors import CalibrationError
from wmr_opt.vision.localize import AnyCalibration, pixel_to_floor

logger = logging.getLogger(__name__)

#: ArUco dictionary used for the robot marker.
ARUCO_DICTIONARY = cv2.aruco.DICT_4X4_50


def read_grey(path: str | Path) -> np.ndarray:
    """Read an image file as 8-bit greyscale; a missing or unreadable file is an error."""
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise CalibrationError(f"cannot read image {path}")
    return image


def chessboard_world_mm(pattern: tuple[int, int], square_mm: float) -> np.ndarray:
    """World coordinates [mm] of the inner corners, in OpenCV's order, ``zw = 0`` (N, 3)."""
    cols, rows = pattern
    grid = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2).astype(float) * square_mm
    return np.column_stack([grid, np.zeros(len(grid))])


def find_chessboard(image: np.ndarray, pattern: tuple[int, int] = (9, 6),
                    square_mm: float = 25.0, subpix_window: int = 11
                    ) -> tuple[np.ndarray, np.ndarray] | None:
    """Chessboard inner corners with sub-pixel refinement.

    Parameters
    ----------
    image : ndarray
        Greyscale (or BGR) image.
    pattern : (int, int)
        Inner corners per row and per column, e.g. ``(9, 6)``.
    square_mm : float
        Side of a square [mm].
    subpix_window : int
        Side of the ``cornerSubPix`` search window [px] (OpenCV's samples use 11).

    Returns
    -------
    (world_mm (N, 3), pixels_px (N, 2)) or None if the board is not found.
    """
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    found, corners = cv2.findChessboardCorners(
        grey, pattern, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not found:
        return None
    half = subpix_window // 2
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 1e-4)
    corners = cv2.cornerSubPix(grey, corners, (half, half), (-1, -1), criteria)
    return chessboard_world_mm(pattern, square_mm), corners.reshape(-1, 2).astype(float)


@dataclass(frozen=True)
class RobotPose:
    """Robot pose on the floor from one frame.

    Parameters
    ----------
    x_mm, y_mm : float
        Marker centre on the floor [mm].
    heading_rad : float
        Direction of the marker's x axis in the floor frame [rad], in (-pi, pi].
    corners_px : ndarray, shape (4, 2)
        Detected marker corners [px].
    """

    x_mm: float
    y_mm: float
    heading_rad: float
    corners_px: np.ndarray


def marker_bitmap(marker_id: int, cells: int = 6) -> np.ndarray:
    """The ArUco marker as a ``cells x cells`` array of 0/1 (border included)."""
    dictionary = cv2.aruco.getPredefinedDictionary(ARUCO_DICTIONARY)
    return (cv2.aruco.generateImageMarker(dictionary, marker_id, cells) > 127).astype(float)


def detect_robot_pose(image: np.ndarray, calibration: AnyCalibration, marker_id: int = 0,
                      height_mm: float = 0.0) -> RobotPose:
    """Floor position and heading of the robot's ArUco marker.

    The four corners are detected (sub-pixel refinement) and back-projected to the plane
    ``zw = height_mm``; the centre is the intersection of the diagonals and the heading
    the direction of the marker's top edge (corner 0 -> 1), averaged with the bottom edge.

    Parameters
    ----------
    image : ndarray
        Greyscale or BGR frame.
    calibration : Calibration or HomographyCalibration
        The calibrated camera.
    marker_id : int
        Id of the robot's marker in :data:`ARUCO_DICTIONARY`.
    height_mm : float
        Height of the marker above the floor [mm].

    Returns
    -------
    RobotPose

    Raises
    ------
    CalibrationError
        If the marker is not in the frame.
    """
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(ARUCO_DICTIONARY),
                                       params)
    corners, ids, _ = detector.detectMarkers(grey)
    if ids is None or marker_id not in ids.ravel():
        found = [] if ids is None else sorted(ids.ravel().tolist())
        raise CalibrationError(f"ArUco marker {marker_id} not found in the frame "
                               f"(found {found})")
    k = int(np.flatnonzero(ids.ravel() == marker_id)[0])
    px = corners[k].reshape(4, 2).astype(float)
    floor = pixel_to_floor(calibration, px, height_mm)
    # centre: intersection of the diagonals 0-2 and 1-3
    p0, p1, p2, p3 = floor
    d1, d2 = p2 - p0, p3 - p1
    denom = d1[0] * d2[1] - d1[1] * d2[0]
    t = ((p1[0] - p0[0]) * d2[1] - (p1[1] - p0[1]) * d2[0]) / denom
    centre = p0 + t * d1
    edge = (p1 - p0) + (p2 - p3)
    heading = math.atan2(edge[1], edge[0])
    return RobotPose(float(centre[0]), float(centre[1]), heading, px)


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
    width, height = size_px
    bitmap = marker_bitmap(marker_id)
    cells = bitmap.shape[0]
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    u, v = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    su = (u[..., None, None] + offsets[None, None, None, :]).repeat(supersample, axis=2)
    sv = (v[..., None, None] + offsets[None, None, :, None]).repeat(supersample, axis=3)
    pixels = np.column_stack([su.ravel(), sv.ravel()])
    floor = pixel_to_floor(calibration, pixels, height_mm)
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
    img = value.reshape(height, width, supersample * supersample).mean(axis=2)
    if blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma_px)
    rng = np.random.default_rng(seed)
    img = img + rng.normal(0.0, noise_std, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)
