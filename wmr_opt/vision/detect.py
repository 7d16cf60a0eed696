"""Detection with OpenCV: chessboard corners for calibration, the robot's ArUco pose.

* :func:`find_chessboard` - ``cv2.findChessboardCorners`` plus ``cv2.cornerSubPix``;
* :func:`detect_robot_pose` - the robot's floor position and heading from one ArUco
  marker on top of it, through the calibrated camera (:mod:`wmr_opt.vision.localize`);
* :func:`detect_blob_pose` - the robot's pose from two coloured discs on its top plate
  (red at the front, blue at the rear by default): HSV threshold, contours, and the
  floor-plane centroid of each disc.

Synthetic frames of the marker and of the discs, for tests and benchmarks, are drawn by
:mod:`wmr_opt.vision.synthetic`.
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


def read_colour(path: str | Path) -> np.ndarray:
    """Read an image file as 8-bit BGR; a missing or unreadable file is an error."""
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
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


@dataclass(frozen=True)
class HsvRange:
    """A colour class in OpenCV's HSV space (H in 0-179, S and V in 0-255).

    Parameters
    ----------
    hue : tuple of (int, int)
        Inclusive hue intervals; red needs two, ``((0, 10), (170, 179))``.
    min_saturation, min_value : int
        Lower bounds of S and V for a pixel to belong to the class.
    """

    hue: tuple[tuple[int, int], ...]
    min_saturation: int = 100
    min_value: int = 60

    def mask(self, hsv: np.ndarray) -> np.ndarray:
        """Binary mask (uint8, 0 or 255) of the pixels of ``hsv`` in this class."""
        out = np.zeros(hsv.shape[:2], np.uint8)
        for lo, hi in self.hue:
            out |= cv2.inRange(hsv, np.array([lo, self.min_saturation, self.min_value]),
                               np.array([hi, 255, 255]))
        return out


#: Default colour classes: a red front disc and a blue rear disc.
RED = HsvRange(((0, 10), (170, 179)))
BLUE = HsvRange(((100, 130),))


@dataclass(frozen=True)
class BlobPose:
    """Robot pose from two coloured blobs.

    Parameters
    ----------
    x_mm, y_mm : float
        Midpoint of the two blob centres on the floor (the plane ``height_mm``) [mm].
    heading_rad : float
        Direction rear -> front blob in the floor frame [rad], in (-pi, pi].
    front_mm, rear_mm : ndarray, shape (2,)
        Blob centres on the floor [mm].
    front_px, rear_px : ndarray, shape (2,)
        Blob centroids in the image (chroma-weighted) [px].
    """

    x_mm: float
    y_mm: float
    heading_rad: float
    front_mm: np.ndarray
    rear_mm: np.ndarray
    front_px: np.ndarray
    rear_px: np.ndarray


def _blob_region(mask: np.ndarray, name: str, min_area_px: float) -> np.ndarray:
    """Filled mask (uint8) of the largest outer contour of ``mask``."""
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    areas = [cv2.contourArea(c) for c in contours]
    if not areas or max(areas) < min_area_px:
        raise CalibrationError(f"{name} blob not found in the frame (largest "
                               f"{max(areas, default=0.0):.0f} px^2 < {min_area_px:g} px^2)")
    region = np.zeros_like(mask)
    cv2.drawContours(region, [contours[int(np.argmax(areas))]], -1, 255, cv2.FILLED)
    return region


def _floor_centroid(calibration: AnyCalibration, weight: np.ndarray, height_mm: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Floor-area-weighted centroid of a blob given per-pixel weights.

    Each pixel with weight ``w > 0`` contributes its floor point with weight ``w A``, ``A``
    the floor area the pixel covers (|det| of the pixel -> floor Jacobian, central
    differences), so the result is the centroid of the blob on the floor, free of the
    perspective and distortion bias of an image centroid.

    Returns
    -------
    (floor_mm (2,), image_px (2,))
    """
    v, u = np.nonzero(weight > 0)
    w = weight[v, u]
    px = np.column_stack([u, v]).astype(float)
    floor = pixel_to_floor(calibration, px, height_mm)
    du = (pixel_to_floor(calibration, px + (0.5, 0.0), height_mm)
          - pixel_to_floor(calibration, px - (0.5, 0.0), height_mm))
    dv = (pixel_to_floor(calibration, px + (0.0, 0.5), height_mm)
          - pixel_to_floor(calibration, px - (0.0, 0.5), height_mm))
    area = np.abs(du[:, 0] * dv[:, 1] - du[:, 1] * dv[:, 0])
    wa = w * area
    return (wa @ floor) / wa.sum(), (w @ px) / w.sum()


def detect_blob_pose(image_bgr: np.ndarray, calibration: AnyCalibration, *,
                     height_mm: float = 0.0, front: HsvRange = RED, rear: HsvRange = BLUE,
                     min_area_px: float = 12.0, rim_px: int = 3) -> BlobPose:
    """Robot position and heading from a front and a rear coloured blob.

    Each blob is found by an HSV threshold (:class:`HsvRange`), a morphological opening
    against speckle noise and the largest outer contour. Its centre is then measured with
    sub-pixel accuracy: over the contour's region grown by ``rim_px`` (to take in the
    blurred rim), each pixel is weighted by its chroma ``max(B, G, R) - min(B, G, R)``
    above the local background - linear in the blob's coverage of the pixel when the
    surroundings are achromatic (grey floor, dark or white plate) - and by the floor area it
    covers, and the weighted mean of the pixels' floor points (plane ``zw = height_mm``) is
    the blob centre. The pose is the midpoint of the two centres and the direction rear ->
    front.

    Parameters
    ----------
    image_bgr : ndarray, shape (H, W, 3), uint8
        Colour frame (OpenCV's BGR order).
    calibration : Calibration or HomographyCalibration
        The calibrated camera.
    height_mm : float
        Height of the blobs above the floor [mm].
    front, rear : HsvRange
        Colour classes of the front and rear blob.
    min_area_px : float
        Smallest accepted blob area in the image [px^2].
    rim_px : int
        Growth of the thresholded region for the centroid [px] (about 3 blur sigmas).

    Returns
    -------
    BlobPose

    Raises
    ------
    CalibrationError
        Not a colour image, or a blob is missing (or smaller than ``min_area_px``).
    """
    if image_bgr.ndim != 3 or image_bgr.shape[2] != 3:
        raise CalibrationError(f"blob detection needs a colour (BGR) frame, got shape "
                               f"{image_bgr.shape}")
    image = image_bgr.astype(np.uint8, copy=False)
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    chroma = (image.max(axis=2).astype(float) - image.min(axis=2).astype(float))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    grow = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * rim_px + 1, 2 * rim_px + 1))
    regions = {}
    for name, colour in (("front", front), ("rear", rear)):
        mask = cv2.morphologyEx(colour.mask(hsv), cv2.MORPH_OPEN, kernel)
        regions[name] = _blob_region(mask, f"{name} ({_colour_label(colour)})", min_area_px)
    centres: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for name, other in (("front", "rear"), ("rear", "front")):
        inner = cv2.dilate(regions[name], grow) > 0
        ring = (cv2.dilate(regions[name], grow, iterations=3) > 0) & ~inner
        keep = inner & ~(cv2.dilate(regions[other], grow) > 0)
        background = float(np.median(chroma[ring])) if ring.any() else 0.0
        weight = np.where(keep, np.maximum(chroma - background, 0.0), 0.0)
        centres[name] = _floor_centroid(calibration, weight, height_mm)
    (f_mm, f_px), (r_mm, r_px) = centres["front"], centres["rear"]
    mid = 0.5 * (f_mm + r_mm)
    d = f_mm - r_mm
    logger.debug("blobs: front %s px, rear %s px", f_px.round(3), r_px.round(3))
    return BlobPose(float(mid[0]), float(mid[1]), math.atan2(d[1], d[0]), f_mm, r_mm,
                    f_px, r_px)


def _colour_label(colour: HsvRange) -> str:
    """A short label of a colour class for messages (``hue 0-10, 170-179``)."""
    return "hue " + ", ".join(f"{lo}-{hi}" for lo, hi in colour.hue)
