"""Figures of the pipeline's stage ``vision``: view, residuals, floor-error map, frame, errors."""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from wmr_opt.vision.figures import residual_figure  # noqa: E402
from wmr_opt.vision.localize import floor_to_pixel, pixel_to_floor, std_map  # noqa: E402
from wmr_opt.vision.model import Calibration  # noqa: E402
from wmr_opt.vision.stage_scenes import frame_size  # noqa: E402

logger = logging.getLogger(__name__)


def view_figure(image: np.ndarray, pixels_px: np.ndarray, path: Path) -> Path:
    """The rendered calibration view with the detected corners.

    Parameters
    ----------
    image : ndarray, shape (H, W), uint8
        The view.
    pixels_px : ndarray, shape (N, 2)
        Corners used by the calibration [px].
    path : pathlib.Path
        Output PNG.

    Returns
    -------
    pathlib.Path
    """
    h, w = image.shape[:2]
    fig, ax = plt.subplots(figsize=(6.4, 6.4 * h / w + 0.5))
    ax.imshow(image, cmap="gray", vmin=0, vmax=255, extent=(-0.5, w - 0.5, h - 0.5, -0.5))
    ax.plot(pixels_px[:, 0], pixels_px[:, 1], "+", color="tab:red", ms=6,
            label=f"{len(pixels_px)} corners (detected + noise)")
    ax.set_xlabel("Xf [px]")
    ax.set_ylabel("Yf [px]")
    ax.set_title(f"Rendered calibration view ({w} x {h} px) and its corners")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def floor_std_figure(calib: Calibration, pixel_noise_px: float, height_mm: float,
                     frames: list[dict[str, float]], path: Path) -> Path:
    """Predicted position std [mm] over the floor the image sees, with the frames' poses.

    Parameters
    ----------
    calib : Calibration
        Our calibration (with its covariance).
    pixel_noise_px : float
        Detection noise of the right panel [px].
    height_mm : float
        Height of the plane [mm].
    frames : list of dict
        Localisation rows (true positions drawn).
    path : pathlib.Path
        Output PNG.

    Returns
    -------
    pathlib.Path
    """
    width, height = frame_size(calib.camera)
    border = np.array([[0, 0], [width - 1, 0], [width - 1, height - 1], [0, height - 1]],
                      float)
    corners = pixel_to_floor(calib, border, height_mm)
    xs = np.linspace(corners[:, 0].min(), corners[:, 0].max(), 61)
    ys = np.linspace(corners[:, 1].min(), corners[:, 1].max(), 49)
    gx, gy = np.meshgrid(xs, ys)
    px = floor_to_pixel(calib, np.column_stack([gx.ravel(), gy.ravel()]), height_mm)
    outside = ~((px[:, 0] >= 0) & (px[:, 0] <= width - 1) & (px[:, 1] >= 0)
                & (px[:, 1] <= height - 1)).reshape(gx.shape)
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 4.6))
    for ax, sigma, label in ((axes[0], 0.0, "calibration only"),
                             (axes[1], pixel_noise_px, f"plus {pixel_noise_px:g} px "
                                                       f"detection noise")):
        grid = np.ma.masked_array(std_map(calib, xs, ys, height_mm, sigma), outside)
        mesh = ax.pcolormesh(xs, ys, grid, shading="auto", cmap="magma")
        fig.colorbar(mesh, ax=ax, label="predicted position std [mm]")
        ax.plot([r["x_true_mm"] for r in frames], [r["y_true_mm"] for r in frames], "c.-",
                ms=4, lw=0.6, label="robot in the frames")
        ax.set_aspect("equal")
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_title(f"Floor position std, {label}")
    axes[0].legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _arrow(ax: Any, calib: Calibration, x: float, y: float, heading_deg: float,
           length_mm: float, height_mm: float, colour: str, label: str) -> None:
    a = math.radians(heading_deg)
    ends = floor_to_pixel(calib, np.array([[x, y], [x + length_mm * math.cos(a),
                                                    y + length_mm * math.sin(a)]]), height_mm)
    ax.annotate("", xy=ends[1], xytext=ends[0],
                arrowprops={"arrowstyle": "->", "color": colour, "lw": 1.6})
    ax.plot(*ends[0], "o", color=colour, ms=4, label=label)


def robot_frame_figure(image: np.ndarray, corners_px: np.ndarray, truth: Calibration,
                       calib: Calibration, row: dict[str, float], side_mm: float,
                       height_mm: float, path: Path) -> Path:
    """One rendered robot frame with the detected corners and pose, and the true pose.

    Parameters
    ----------
    image : ndarray, shape (H, W), uint8
        The frame.
    corners_px : ndarray, shape (4, 2)
        Detected corners [px].
    truth, calib : Calibration
        The true camera (draws the true pose) and ours (draws the detected pose).
    row : dict
        The frame's localisation row.
    side_mm, height_mm : float
        The marker [mm].
    path : pathlib.Path
        Output PNG.

    Returns
    -------
    pathlib.Path
    """
    h, w = image.shape[:2]
    fig, ax = plt.subplots(figsize=(6.4, 6.4 * h / w + 0.5))
    ax.imshow(image, cmap="gray", vmin=0, vmax=255, extent=(-0.5, w - 0.5, h - 0.5, -0.5))
    ring = np.vstack([corners_px, corners_px[:1]])
    ax.plot(ring[:, 0], ring[:, 1], "-", color="tab:orange", lw=1.0, label="detected corners")
    _arrow(ax, truth, row["x_true_mm"], row["y_true_mm"], row["heading_true_deg"], side_mm,
           height_mm, "tab:green", "true pose")
    _arrow(ax, calib, row["x_mm"], row["y_mm"], row["heading_deg"], 0.8 * side_mm,
           height_mm, "tab:red", "detected pose")
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_xlabel("Xf [px]")
    ax.set_ylabel("Yf [px]")
    ax.set_title(f"Robot frame at t = {row['t_s']:.2f} s: error "
                 f"{row['position_error_mm']:.3f} mm, {row['heading_error_deg']:.3f} deg")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def error_figure(frames: list[dict[str, float]], path: Path) -> Path:
    """Position and heading errors of the frames over the run's time.

    Parameters
    ----------
    frames : list of dict
        Localisation rows.
    path : pathlib.Path
        Output PNG.

    Returns
    -------
    pathlib.Path
    """
    t = np.array([r["t_s"] for r in frames])

    def col(key: str) -> np.ndarray:
        return np.array([r[key] for r in frames])

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8.0, 6.0), sharex=True)
    a1.plot(t, col("position_error_mm"), "o-", ms=3, label="our calibration")
    a1.plot(t, col("detection_position_error_mm"), "s--", ms=3,
            label="true camera (detection only)")
    a1.plot(t, col("predicted_position_std_mm"), ":", color="k",
            label="predicted std (calibration)")
    a1.set_ylabel("position error [mm]")
    a1.set_title("Localisation error along the nominal run")
    a1.legend(fontsize=8)
    a2.plot(t, col("heading_error_deg"), "o-", ms=3, label="our calibration")
    a2.plot(t, col("detection_heading_error_deg"), "s--", ms=3, label="true camera")
    pred = col("predicted_heading_std_deg")
    a2.plot(t, pred, ":", color="k", label="+- predicted std (calibration)")
    a2.plot(t, -pred, ":", color="k")
    a2.set_xlabel("time [s]")
    a2.set_ylabel("heading error [deg]")
    a2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def draw_all(folder: Path, truth: Calibration, calib: Calibration, world_mm: np.ndarray,
             pixels_px: np.ndarray, view: np.ndarray, frame: np.ndarray,
             corners_px: np.ndarray, loc: dict[str, Any], pixel_noise_px: float
             ) -> dict[str, Path]:
    """Every figure of the stage into ``folder``.

    Parameters
    ----------
    folder : pathlib.Path
        The stage's folder.
    truth, calib : Calibration
        True camera and our calibration.
    world_mm, pixels_px : ndarray
        Calibration points [mm] and their measured pixels [px].
    view, frame : ndarray
        The calibration view and the robot frame shown.
    corners_px : ndarray, shape (4, 2)
        The shown frame's detected corners [px].
    loc : dict
        The localisation record.
    pixel_noise_px : float
        Detection noise of the floor map's right panel [px].

    Returns
    -------
    dict
        Name -> PNG path.
    """
    rows = loc["frames"]
    shown = rows[len(rows) // 2]
    side, height = loc["marker_side_mm"], loc["marker_height_mm"]
    return {
        "calibration_view": view_figure(view, pixels_px, folder / "fig_calibration_view.png"),
        "residuals": residual_figure(calib, world_mm, pixels_px, folder / "fig_residuals.png"),
        "floor_std": floor_std_figure(calib, pixel_noise_px, height, rows,
                                      folder / "fig_floor_std.png"),
        "robot_frame": robot_frame_figure(frame, corners_px, truth, calib, shown, side,
                                          height, folder / "fig_robot_frame.png"),
        "localisation_error": error_figure(rows, folder / "fig_localisation_error.png"),
    }
