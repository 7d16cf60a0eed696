"""Scenes the pipeline's ``vision`` stage renders with a known camera: the board and the robot.

* :func:`true_camera` - the camera that "takes" the views, from its intrinsics and its pose
  (the paper's Table 1 by default in the stage);
* :func:`render_chessboard_view` and :func:`view_corners` - the calibration view (a
  chessboard of ``squares`` centred on the floor origin, a white quiet zone of one square,
  a grey floor) rendered through the camera model, and its detected, named corners;
* :func:`render_marker_roi` - a frame of the robot's ArUco marker at a pose, the same image
  :func:`wmr_opt.vision.synthetic.render_marker_frame` draws, but only the pixels near the
  marker are traced through the camera model (the rest of the frame is the uniform grey
  floor), which makes a frame about ten times cheaper;
* :func:`marker_corners_mm` - the true floor positions of the marker's four corners.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from wmr_opt.errors import CalibrationError
from wmr_opt.vision.detect import find_chessboard
from wmr_opt.vision.localize import floor_to_pixel, pixel_to_floor
from wmr_opt.vision.model import Calibration
from wmr_opt.vision.sensor import CameraConstants, rotation_from_rpy
from wmr_opt.vision.synthetic import finish_frame, marker_bitmap, supersampled_floor

logger = logging.getLogger(__name__)

#: Grey levels of the scenes: floor, white paper, black print.
FLOOR_GREY, WHITE, BLACK = 128.0, 225.0, 30.0


def true_camera(camera: CameraConstants, f_mm: float, kappa1_per_mm2: float,
                T_mm: tuple[float, float, float], R_deg: tuple[float, float, float]
                ) -> Calibration:
    """The true camera from its intrinsics and its pose in Tsai's convention.

    Parameters
    ----------
    camera : CameraConstants
        Sensor constants (image centre at their nominal values).
    f_mm : float
        Effective focal length [mm].
    kappa1_per_mm2 : float
        Radial distortion [1/mm^2].
    T_mm : tuple of float
        Translation (Tx, Ty, Tz) [mm]; camera = R world + T.
    R_deg : tuple of float
        Rotation angles (Rx, Ry, Rz) [deg] of R (Tsai's convention).

    Returns
    -------
    Calibration
        Without diagnostics.
    """
    R = rotation_from_rpy(*np.radians(np.asarray(R_deg, dtype=float)))
    return Calibration(camera, R, np.asarray(T_mm, dtype=float), float(f_mm),
                       float(kappa1_per_mm2), 0.0, camera.Cx_px, camera.Cy_px, camera.sx)


def frame_size(camera: CameraConstants) -> tuple[int, int]:
    """Image width and height [px] of ``camera`` (twice the centre when not given)."""
    return (int(camera.width_px or round(2 * camera.Cx_px)),
            int(camera.height_px or round(2 * camera.Cy_px)))


def render_chessboard_view(truth: Calibration, squares: tuple[int, int], square_mm: float,
                           *, blur_sigma_px: float = 0.7, noise_std: float = 2.0,
                           supersample: int = 4, seed: int = 0) -> np.ndarray:
    """The calibration view: a chessboard on the floor, centred on the origin.

    Parameters
    ----------
    truth : Calibration
        The camera that takes the view.
    squares : (int, int)
        Squares along x and y (inner corners: one fewer each).
    square_mm : float
        Side of a square [mm].
    blur_sigma_px : float
        Gaussian blur [px].
    noise_std : float
        Additive grey-level noise (std) [grey levels].
    supersample : int
        Samples per pixel side (anti-aliasing).
    seed : int
        Seed of the grey-level noise.

    Returns
    -------
    ndarray, shape (height, width), uint8
    """
    size = frame_size(truth.camera)
    floor = supersampled_floor(truth, size, supersample, 0.0)
    nx, ny = squares
    k = np.floor((floor[:, 0] + nx * square_mm / 2) / square_mm)
    m = np.floor((floor[:, 1] + ny * square_mm / 2) / square_mm)
    board = (k >= 0) & (k < nx) & (m >= 0) & (m < ny)
    quiet = (k >= -1) & (k < nx + 1) & (m >= -1) & (m < ny + 1)
    value = np.where(board, np.where((k + m) % 2 == 0, BLACK, WHITE),
                     np.where(quiet, WHITE, FLOOR_GREY))
    value[~np.isfinite(floor).all(axis=1)] = FLOOR_GREY
    return finish_frame(value, size, supersample, blur_sigma_px, noise_std, seed)


def view_corners(image: np.ndarray, truth: Calibration, squares: tuple[int, int],
                 square_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Detected inner corners of the calibration view, each named by its board point.

    The corners come from :func:`wmr_opt.vision.detect.find_chessboard`; each is named by
    the board's grid point nearest to its floor point through ``truth`` (the board's
    layout is known; the detection errors are a small fraction of a square).

    Parameters
    ----------
    image : ndarray
        The view (:func:`render_chessboard_view`).
    truth : Calibration
        The camera that took it.
    squares : (int, int)
        Squares along x and y.
    square_mm : float
        Side of a square [mm].

    Returns
    -------
    (world_mm (N, 3), pixels_px (N, 2))
        Board points on the floor (``zw = 0``) [mm] and their detected pixels [px].

    Raises
    ------
    CalibrationError
        The board is not found whole in the view, or a corner is not near a grid point.
    """
    nx, ny = squares
    found = find_chessboard(image, (nx - 1, ny - 1), square_mm)
    if found is None:
        raise CalibrationError(
            f"the {nx} x {ny} chessboard ({square_mm:g} mm squares) was not found in the "
            f"rendered calibration view; the camera must see all of it")
    _, pixels = found
    offset = np.array([nx, ny]) * square_mm / 2
    floor = pixel_to_floor(truth, pixels) + offset
    grid = np.round(floor / square_mm) * square_mm
    worst = float(np.abs(floor - grid).max())
    if worst > square_mm / 4:
        raise CalibrationError(f"a detected corner lies {worst:.2f} mm from every grid point "
                               f"of the board (expected < {square_mm / 4:g} mm)")
    world = grid - offset
    return np.column_stack([world, np.zeros(len(world))]), pixels


def facing(truth: Calibration) -> float:
    """+1 when the camera is on the floor frame's ``zw > 0`` side, else -1.

    A marker printed face up is seen as printed only if its bitmap's rows run along
    ``-facing * y_marker``: in a floor frame whose z points away from the camera (the
    paper's pose: R near I, Tz > 0) the layout of
    :func:`wmr_opt.vision.synthetic.render_marker_frame` would be seen mirrored.

    Parameters
    ----------
    truth : Calibration
        The camera.

    Returns
    -------
    float
    """
    return 1.0 if truth.camera_centre_mm[2] >= 0 else -1.0


def marker_corners_mm(x_mm: float, y_mm: float, heading_rad: float, side_mm: float,
                      up: float = 1.0) -> np.ndarray:
    """True floor positions (4, 2) [mm] of the marker's corners, in ArUco's order.

    Corner 0 is the bitmap's top-left, 1 top-right (along the heading from 0), 2
    bottom-right, 3 bottom-left, as :func:`render_marker_roi` lays the bitmap out.

    Parameters
    ----------
    x_mm, y_mm : float
        Marker centre [mm].
    heading_rad : float
        Direction of the marker's x axis [rad].
    side_mm : float
        Side of the marker's black square [mm].
    up : float
        :func:`facing` of the camera (+1: the bitmap's top towards the marker's +y).

    Returns
    -------
    ndarray, shape (4, 2)
    """
    h = side_mm / 2
    local = np.array([[-h, h], [h, h], [h, -h], [-h, -h]]) * np.array([1.0, up])
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.array([x_mm, y_mm])


def marker_outline_px(truth: Calibration, x_mm: float, y_mm: float, heading_rad: float,
                      half_mm: float, height_mm: float = 0.0, per_side: int = 8) -> np.ndarray:
    """Pixels (4 per_side, 2) [px] of a square of half side ``half_mm`` around the marker."""
    t = np.linspace(-1.0, 1.0, per_side, endpoint=False)
    ones = np.ones_like(t)
    local = half_mm * np.concatenate([np.column_stack([t, ones]), np.column_stack([ones, -t]),
                                      np.column_stack([-t, -ones]),
                                      np.column_stack([-ones, t])])
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    floor = local @ np.array([[c, -s], [s, c]]).T + np.array([x_mm, y_mm])
    return floor_to_pixel(truth, floor, height_mm)


def render_marker_roi(truth: Calibration, x_mm: float, y_mm: float, heading_rad: float, *,
                      side_mm: float, height_mm: float = 0.0, marker_id: int = 0,
                      blur_sigma_px: float = 0.7, noise_std: float = 2.0,
                      supersample: int = 4, margin_px: int = 4, seed: int = 0) -> np.ndarray:
    """A frame of the robot's ArUco marker, tracing only the pixels near the marker.

    The marker (black cells on white, a white quiet zone of one cell) lies in the plane
    ``height_mm`` above the floor, centred on ``(x_mm, y_mm)``, its x axis at
    ``heading_rad``, on a uniform grey floor. The pixels of the marker's bounding box
    (grown by ``margin_px``) are supersampled through the camera model as
    :func:`wmr_opt.vision.synthetic.render_marker_frame` does; the others image the floor.
    The bitmap is laid out so that the camera sees it as printed (:func:`facing`); for a
    camera on the ``zw > 0`` side the frame equals ``render_marker_frame``'s.

    Parameters
    ----------
    truth : Calibration
        The camera that takes the frame.
    x_mm, y_mm, heading_rad : float
        Marker pose [mm, mm, rad].
    side_mm : float
        Side of the marker's black square [mm].
    height_mm : float
        Height of the marker above the floor [mm].
    marker_id : int
        Id in :data:`wmr_opt.vision.detect.ARUCO_DICTIONARY`.
    blur_sigma_px, noise_std : float
        Gaussian blur [px] and grey-level noise [grey levels].
    supersample : int
        Samples per pixel side.
    margin_px : int
        Growth of the traced box [px] (covers the blur and the lens' bowing of the edges).
    seed : int
        Seed of the noise.

    Returns
    -------
    ndarray, shape (height, width), uint8
    """
    width, height = frame_size(truth.camera)
    bitmap = marker_bitmap(marker_id)
    cells = bitmap.shape[0]
    cell_mm = side_mm / cells
    box = marker_outline_px(truth, x_mm, y_mm, heading_rad, side_mm / 2 + cell_mm, height_mm)
    u0, v0 = np.floor(box.min(axis=0)).astype(int) - margin_px
    u1, v1 = np.ceil(box.max(axis=0)).astype(int) + margin_px
    u0, v0, u1, v1 = max(u0, 0), max(v0, 0), min(u1, width - 1), min(v1, height - 1)
    value = np.full((height, width, supersample * supersample), FLOOR_GREY)
    if u1 >= u0 and v1 >= v0:
        offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
        ou, ov = np.meshgrid(offsets, offsets)
        u, v = np.meshgrid(np.arange(u0, u1 + 1, dtype=float), np.arange(v0, v1 + 1,
                                                                          dtype=float))
        pixels = np.column_stack([(u[..., None] + ou.ravel()).ravel(),
                                  (v[..., None] + ov.ravel()).ravel()])
        floor = pixel_to_floor(truth, pixels, height_mm)
        c, s = math.cos(heading_rad), math.sin(heading_rad)
        dx, dy = floor[:, 0] - x_mm, floor[:, 1] - y_mm
        a, b = c * dx + s * dy, -s * dx + c * dy
        col = np.floor((a + side_mm / 2) / cell_mm).astype(int)
        row = np.floor((side_mm / 2 - facing(truth) * b) / cell_mm).astype(int)
        inside = (col >= 0) & (col < cells) & (row >= 0) & (row < cells)
        quiet = (np.abs(a) < side_mm / 2 + cell_mm) & (np.abs(b) < side_mm / 2 + cell_mm)
        roi = np.full(a.shape, FLOOR_GREY)
        roi[quiet] = 255.0
        roi[inside] = 255.0 * bitmap[row[inside], col[inside]]
        roi[~np.isfinite(a)] = FLOOR_GREY
        value[v0:v1 + 1, u0:u1 + 1] = roi.reshape(v1 - v0 + 1, u1 - u0 + 1, -1)
    return finish_frame(value.reshape(-1), (width, height), supersample, blur_sigma_px,
                        noise_std, seed)
