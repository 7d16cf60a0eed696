"""Report material of a calibration: residual vectors, position-std map, Table 1 comparison."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from wmr_opt.vision.localize import AnyCalibration, std_map  # noqa: E402
from wmr_opt.vision.model import Calibration  # noqa: E402

logger = logging.getLogger(__name__)

#: The paper's Table 1 (Kim, section 4.2): parameter -> (value, unit).
PAPER_TABLE1 = {
    "f": (7.96, "mm"),
    "kappa1": (0.003946, "1/mm^2"),
    "Tx": (1.49, "mm"),
    "Ty": (2.84, "mm"),
    "Tz": (429.38, "mm"),
    "Rx": (5.98, "deg"),
    "Ry": (8.73, "deg"),
    "Rz": (-0.02, "deg"),
    "distorted error mean": (2.1565, "px"),
    "distorted error std": (0.5872, "px"),
    "distorted error max": (2.9780, "px"),
    "undistorted error mean": (2.1432, "px"),
    "undistorted error std": (0.5804, "px"),
    "undistorted error max": (2.9322, "px"),
}


def residual_figure(calibration: AnyCalibration, world_mm: np.ndarray, pixels_px: np.ndarray,
                    path: str | Path, scale: float | None = None) -> Path:
    """Residual vectors (measured minus predicted, magnified) over the image; PNG or SVG.

    Parameters
    ----------
    calibration : Calibration or HomographyCalibration
        The calibrated camera.
    world_mm : ndarray, shape (N, 3)
        Calibration points [mm].
    pixels_px : ndarray, shape (N, 2)
        Their measured pixels [px].
    path : str or Path
        Output file (suffix decides the format).
    scale : float, optional
        Magnification of the vectors (default: longest vector 1/15 of the image width).

    Returns
    -------
    Path
    """
    path = Path(path)
    predicted = calibration.world_to_pixel(world_mm)
    residual = pixels_px - predicted
    length = np.hypot(*residual.T)
    width = calibration.camera.width_px or float(np.max(pixels_px[:, 0]) * 1.1)
    height = calibration.camera.height_px or float(np.max(pixels_px[:, 1]) * 1.1)
    if scale is None:
        scale = (width / 15.0) / max(float(length.max()), 1e-12)
    fig, ax = plt.subplots(figsize=(7.0, 7.0 * height / width + 0.6))
    ax.scatter(pixels_px[:, 0], pixels_px[:, 1], s=6, c="k", label="measured")
    quiver = ax.quiver(predicted[:, 0], predicted[:, 1], residual[:, 0] * scale,
                       residual[:, 1] * scale, length, angles="xy", scale_units="xy",
                       scale=1.0, cmap="viridis", width=0.003)
    fig.colorbar(quiver, ax=ax, label="residual [px]")
    ax.set_xlim(0, width)
    ax.set_ylim(height, 0)
    ax.set_aspect("equal")
    ax.set_xlabel("Xf [px]")
    ax.set_ylabel("Yf [px]")
    rms = math.sqrt(float(np.mean(length ** 2)))
    ax.set_title(f"Residual vectors x{scale:.0f} (RMS {rms:.4f} px, max {length.max():.4f} px)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def std_map_figure(calibration: AnyCalibration, world_mm: np.ndarray, path: str | Path,
                   height_mm: float = 0.0, pixel_std_px: float = 0.0) -> Path:
    """Map of the predicted position std [mm] over the floor covered by the target."""
    path = Path(path)
    lo = world_mm[:, :2].min(axis=0)
    hi = world_mm[:, :2].max(axis=0)
    xs = np.linspace(lo[0], hi[0], 41)
    ys = np.linspace(lo[1], hi[1], 41)
    grid = std_map(calibration, xs, ys, height_mm, pixel_std_px)
    fig, ax = plt.subplots(figsize=(6.5, 5.0))
    mesh = ax.pcolormesh(xs, ys, grid, shading="auto", cmap="magma")
    fig.colorbar(mesh, ax=ax, label="predicted position std [mm]")
    ax.plot(world_mm[:, 0], world_mm[:, 1], "c.", ms=3)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(f"Position std at height {height_mm:g} mm (detection noise "
                 f"{pixel_std_px:g} px)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def table1_markdown(calibration: AnyCalibration, world_mm: np.ndarray,
                    pixels_px: np.ndarray) -> str:
    """A Markdown table of this calibration next to the paper's Table 1."""
    dist, und = calibration.error_stats(world_mm, pixels_px)
    ours: dict[str, float] = {
        "distorted error mean": dist.mean_px, "distorted error std": dist.std_px,
        "distorted error max": dist.max_px, "undistorted error mean": und.mean_px,
        "undistorted error std": und.std_px, "undistorted error max": und.max_px,
        "kappa1": calibration.kappa1_per_mm2,
    }
    if isinstance(calibration, Calibration):
        rx, ry, rz = (math.degrees(a) for a in calibration.rpy_rad)
        ours.update({"f": calibration.f_mm, "Tx": calibration.T_mm[0],
                     "Ty": calibration.T_mm[1], "Tz": calibration.T_mm[2], "Rx": rx,
                     "Ry": ry, "Rz": rz})
    lines = ["| quantity | unit | paper (Table 1) | this calibration |",
             "| --- | --- | --- | --- |"]
    for key, (value, unit) in PAPER_TABLE1.items():
        mine = ours.get(key)
        lines.append(f"| {key} | {unit} | {value:g} | "
                     f"{'n/a' if mine is None else f'{mine:.6g}'} |")
    lines.append(f"| RMS distorted error | px | {_paper_rms():.4f} | {dist.rms_px:.4f} |")
    return "\n".join(lines) + "\n"


def _paper_rms() -> float:
    """RMS implied by the paper's distorted error mean and std (``sqrt(mean^2 + std^2)``)."""
    mean = PAPER_TABLE1["distorted error mean"][0]
    std = PAPER_TABLE1["distorted error std"][0]
    return math.sqrt(mean ** 2 + std ** 2)

