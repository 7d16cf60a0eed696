"""Localising the robot in frames rendered along the nominal run (stage ``vision``).

The paper's camera sees about 0.26 m x 0.21 m of the floor from 429 mm; the nominal run's
path spans about 0.9 m x 1.0 m, far from the point under the camera. The calibrated camera
is kept where it is and the run is mapped into its view: the path is scaled about the
centre of its bounding box by the largest factor ``s <= 1`` that keeps the whole marker
(with its quiet zone, at any heading) :data:`MARGIN_PX` inside the frame at every instant,
and that centre is placed where the optical axis meets the marker's plane; the headings
are the run's. Each frame then tests the camera at another place of its view and another
heading.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wmr_opt.errors import CalibrationError, ConfigError
from wmr_opt.vision.detect import detect_robot_pose
from wmr_opt.vision.localize import floor_to_pixel, pixel_to_floor
from wmr_opt.vision.model import Calibration
from wmr_opt.vision.stage_pose import calibration_pose_covariance, wrap_angle_rad
from wmr_opt.vision.stage_scenes import frame_size, render_marker_roi

logger = logging.getLogger(__name__)

#: Least distance of the marker's quiet zone from the frame's edge [px].
MARGIN_PX = 6.0


@dataclass(frozen=True)
class ViewMapping:
    """The map of the run's path into the camera's view: ``c_view + s (p - c_path)``.

    Attributes
    ----------
    scale : float
        ``s`` (dimensionless, <= 1).
    path_centre_mm : ndarray, shape (2,)
        Centre of the path's bounding box in the run's frame [mm].
    view_centre_mm : ndarray, shape (2,)
        Where the optical axis meets the marker's plane, in the floor frame [mm].
    """

    scale: float
    path_centre_mm: np.ndarray
    view_centre_mm: np.ndarray

    def apply(self, xy_mm: np.ndarray) -> np.ndarray:
        """Mapped floor positions (N, 2) [mm] of run positions ``xy_mm`` (N, 2) [mm]."""
        return self.view_centre_mm + self.scale * (np.asarray(xy_mm) - self.path_centre_mm)

    def record(self) -> dict[str, Any]:
        """JSON-ready description."""
        return {"scale": self.scale, "path_centre_mm": self.path_centre_mm.tolist(),
                "view_centre_mm": self.view_centre_mm.tolist()}


def _fits(truth: Calibration, mapping: ViewMapping, xy_mm: np.ndarray, radius_mm: float,
          height_mm: float) -> bool:
    """Whether a disc of ``radius_mm`` around every mapped point images inside the frame."""
    width, height = frame_size(truth.camera)
    angles = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
    ring = radius_mm * np.column_stack([np.cos(angles), np.sin(angles)])
    points = (mapping.apply(xy_mm)[:, None, :] + ring[None]).reshape(-1, 2)
    px = floor_to_pixel(truth, points, height_mm)
    return bool(np.all(np.isfinite(px)) and np.all(px >= MARGIN_PX)
                and np.all(px[:, 0] <= width - 1 - MARGIN_PX)
                and np.all(px[:, 1] <= height - 1 - MARGIN_PX))


def view_mapping(truth: Calibration, xy_mm: np.ndarray, side_mm: float,
                 height_mm: float) -> ViewMapping:
    """The largest map of the path into the view that keeps the marker inside the frame.

    Parameters
    ----------
    truth : Calibration
        The camera that takes the frames.
    xy_mm : ndarray, shape (N, 2)
        The run's positions [mm].
    side_mm : float
        Side of the marker's black square [mm].
    height_mm : float
        Height of the marker above the floor [mm].

    Returns
    -------
    ViewMapping

    Raises
    ------
    ConfigError
        Naming ``run.vision.marker_side_mm`` when the marker does not fit even at the centre.
    """
    centre = 0.5 * (xy_mm.min(axis=0) + xy_mm.max(axis=0))
    axis = pixel_to_floor(truth, np.array([[truth.Cx_px, truth.Cy_px]]), height_mm)[0]
    radius = math.sqrt(2.0) * side_mm / 2 * (1 + 2 / 6)  # 6 cells, quiet zone of one
    sub = xy_mm[np.linspace(0, len(xy_mm) - 1, min(len(xy_mm), 400)).astype(int)]
    if not _fits(truth, ViewMapping(0.0, centre, axis), sub, radius, height_mm):
        raise ConfigError(f"run.vision.marker_side_mm: a {side_mm:g} mm marker does not fit "
                          f"in the camera's view (expected a smaller marker)")
    lo, hi = 0.0, 1.0
    if not _fits(truth, ViewMapping(hi, centre, axis), sub, radius, height_mm):
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if _fits(truth, ViewMapping(mid, centre, axis), sub, radius,
                                        height_mm) else (lo, mid)
    else:
        lo = hi
    return ViewMapping(lo, centre, axis)


def frame_instants(t_s: np.ndarray, frames: int) -> np.ndarray:
    """Indices of ``frames`` samples of the trace, evenly spread over its time span."""
    return np.unique(np.round(np.linspace(0, len(t_s) - 1, frames)).astype(int))


def localise_frame(truth: Calibration, calibration: Calibration, pose: np.ndarray, *,
                   side_mm: float, height_mm: float, seed: int
                   ) -> tuple[dict[str, float], np.ndarray, np.ndarray]:
    """Render one frame at the true pose, detect the marker, compare with the truth.

    Parameters
    ----------
    truth : Calibration
        The camera that takes the frame.
    calibration : Calibration
        Our calibration (with its covariance).
    pose : ndarray, shape (3,)
        True ``(x_mm, y_mm, heading_rad)`` in the floor frame.
    side_mm, height_mm : float
        Marker side and height [mm].
    seed : int
        Seed of the frame's grey-level noise.

    Returns
    -------
    (row, image, corners_px)
        ``row``: the frame's numbers (estimated pose, errors with our calibration and with
        the true camera, the calibration-predicted std); the frame; the detected corners.
    """
    image = render_marker_roi(truth, *pose, side_mm=side_mm, height_mm=height_mm, seed=seed)
    try:
        ours = detect_robot_pose(image, calibration, height_mm=height_mm)
    except CalibrationError as err:
        raise CalibrationError(f"frame at ({pose[0]:.1f}, {pose[1]:.1f}) mm: {err}") from None
    corners = ours.corners_px
    true_cam = detect_robot_pose(image, truth, height_mm=height_mm)
    cov = calibration_pose_covariance(calibration, corners, height_mm)
    row = {"x_true_mm": float(pose[0]), "y_true_mm": float(pose[1]),
           "heading_true_deg": math.degrees(pose[2]), "x_mm": ours.x_mm, "y_mm": ours.y_mm,
           "heading_deg": math.degrees(ours.heading_rad),
           "position_error_mm": math.hypot(ours.x_mm - pose[0], ours.y_mm - pose[1]),
           "heading_error_deg": math.degrees(float(wrap_angle_rad(ours.heading_rad - pose[2]))),
           "detection_position_error_mm": math.hypot(true_cam.x_mm - pose[0],
                                                     true_cam.y_mm - pose[1]),
           "detection_heading_error_deg": math.degrees(float(wrap_angle_rad(
               true_cam.heading_rad - pose[2]))),
           "predicted_position_std_mm": math.sqrt(max(cov[0, 0] + cov[1, 1], 0.0)),
           "predicted_heading_std_deg": math.degrees(math.sqrt(max(cov[2, 2], 0.0)))}
    return row, image, corners


def localise_run(truth: Calibration, calibration: Calibration, trace: Path, *, frames: int,
                 side_mm: float, height_mm: float, seed: int
                 ) -> tuple[dict[str, Any], np.ndarray, np.ndarray]:
    """Localise the robot in ``frames`` frames along the run of ``trace``.

    Parameters
    ----------
    truth, calibration : Calibration
        The true camera and our calibration.
    trace : pathlib.Path
        The nominal run's ``trace.npz`` (``t_s``, ``ch_x_m``, ``ch_y_m``, ``ch_phi_rad``).
    frames : int
        How many frames.
    side_mm, height_mm : float
        Marker side and height [mm].
    seed : int
        Seed of the frames' noise (frame ``k`` uses ``1000 seed + k``).

    Returns
    -------
    (record, image, corners_px)
        ``record``: the mapping (with the sizes of the path and of the floor the image
        spans [mm], and the fraction of the run's positions the camera sees unmapped),
        one row per frame (with ``t_s``), RMS and max of the errors; the middle frame
        and its detected corners (for the report's figure).
    """
    with np.load(trace) as z:
        t_s, xy = z["t_s"], 1e3 * np.column_stack([z["ch_x_m"], z["ch_y_m"]])
        phi = z["ch_phi_rad"]
    mapping = view_mapping(truth, xy, side_mm, height_mm)
    width, height = frame_size(truth.camera)
    px = floor_to_pixel(truth, xy, height_mm)
    in_view = float(np.mean((px[:, 0] >= 0) & (px[:, 0] <= width - 1) & (px[:, 1] >= 0)
                            & (px[:, 1] <= height - 1)))
    edge = np.linspace(0.0, 1.0, 17)
    border = np.concatenate([np.column_stack([edge * (width - 1), np.zeros(17)]),
                             np.column_stack([edge * (width - 1), np.full(17, height - 1)]),
                             np.column_stack([np.zeros(17), edge * (height - 1)]),
                             np.column_stack([np.full(17, width - 1), edge * (height - 1)])])
    view_size = np.ptp(pixel_to_floor(truth, border, height_mm), axis=0)
    rows, shown = [], (None, None)
    index = frame_instants(t_s, frames)
    for k, i in enumerate(index):
        pose = np.array([*mapping.apply(xy[i]), float(wrap_angle_rad(phi[i]))])
        row, image, corners = localise_frame(truth, calibration, pose, side_mm=side_mm,
                                             height_mm=height_mm, seed=1000 * seed + k)
        rows.append({"t_s": float(t_s[i]), **row})
        if k == len(index) // 2:
            shown = (image, corners)
    record = {"mapping": {**mapping.record(), "path_size_mm": np.ptp(xy, axis=0).tolist(),
                          "view_size_mm": view_size.tolist(),
                          "unmapped_in_view_fraction": in_view}, "marker_side_mm": side_mm,
              "marker_height_mm": height_mm, "frames": rows, **error_summary(rows)}
    return record, shown[0], shown[1]


def error_summary(rows: list[dict[str, float]]) -> dict[str, float]:
    """RMS and max of the frames' errors and RMS of their predicted std.

    Parameters
    ----------
    rows : list of dict
        Rows of :func:`localise_frame`.

    Returns
    -------
    dict
        ``<quantity>_rms_<unit>`` and ``<quantity>_max_<unit>`` for the position and
        heading errors (ours and the true camera's) and the predicted std.
    """
    out: dict[str, float] = {}
    for name, unit in (("position_error", "mm"), ("heading_error", "deg"),
                       ("detection_position_error", "mm"),
                       ("detection_heading_error", "deg"),
                       ("predicted_position_std", "mm"), ("predicted_heading_std", "deg")):
        v = np.array([r[f"{name}_{unit}"] for r in rows])
        out[f"{name}_rms_{unit}"] = float(np.sqrt(np.mean(v ** 2)))
        out[f"{name}_max_{unit}"] = float(np.abs(v).max())
    return out
