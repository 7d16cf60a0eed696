"""The calibration of the pipeline's ``vision`` stage: settings, view, records.

The true camera is the paper's (Table 1: f, kappa1, T, R; the sensor constants of
``run.vision.camera``). It renders a calibration view of a 13 x 9 chessboard of 16 mm
squares centred on the floor origin; OpenCV finds its 96 inner corners, noise of
``pixel_noise_px`` is added to each coordinate (the detection error of a real camera,
which the clean rendering does not have), and Tsai's method (Stage 1 linear, Stage 2 as
a CasADi NLP, by default then the maximum-likelihood refinement) calibrates with the
covariance of the parameters; repeated calibrations with fresh noise check that
covariance (:mod:`.stage_check`). The paper's pose tilts the target only about 10.6 deg
from the image plane, below the 15 deg at which f and Tz separate well: the stage keeps
Tsai's f and Tz (no homography fallback) and shows how wide their uncertainty is.

* :func:`read_settings` - the stage's settings (:class:`VisionStageKeys`, read by the one
  config reader) checked, and the true camera built (:class:`VisionSettings`);
* :func:`calibrate_view` - render the view, detect its corners, add the noise, calibrate;
* :func:`calibration_record` - the calibration's numbers beside the truth and the paper's.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wmr_opt.config import Table, read_table
from wmr_opt.errors import ConfigError, WmrOptError
from wmr_opt.vision.figures import PAPER_TABLE1
from wmr_opt.vision.localize import position_std_mm
from wmr_opt.vision.model import Calibration
from wmr_opt.vision.sensor import CameraConstants
from wmr_opt.vision.stage_check import check_covariance
from wmr_opt.vision.stage_keys import VisionStageKeys
from wmr_opt.vision.stage_scenes import (
    frame_size,
    render_chessboard_view,
    true_camera,
    view_corners,
)
from wmr_opt.vision.tsai import calibrate

logger = logging.getLogger(__name__)

#: The calibration board: squares along x and y, side [mm] (12 x 8 inner corners).
BOARD_SQUARES = (13, 9)
BOARD_SQUARE_MM = 16.0
#: Per-coordinate pixel std [px] implied by the paper's mean error 2.1565 px (Table 1)
#: for isotropic Gaussian errors: mean = sigma sqrt(pi / 2).
PAPER_PIXEL_STD_PX = PAPER_TABLE1["distorted error mean"][0] / math.sqrt(math.pi / 2)
#: The calibrated parameters shown beside the truth: (name, unit, PAPER_TABLE1 key).
PARAMETERS = (("f", "mm", "f"), ("kappa1", "1/mm^2", "kappa1"), ("Tx", "mm", "Tx"),
              ("Ty", "mm", "Ty"), ("Tz", "mm", "Tz"), ("Rx", "deg", "Rx"),
              ("Ry", "deg", "Ry"), ("Rz", "deg", "Rz"))


@dataclass(frozen=True)
class VisionSettings:
    """The checked settings of the pipeline's ``vision`` stage (``run.vision``).

    Attributes
    ----------
    camera : CameraConstants
        Sensor constants of the true camera.
    truth : Calibration
        The true camera.
    pixel_noise_px : float
        Noise added to each corner coordinate [px].
    method : str
        ``"full"`` or ``"basic"``.
    repeats : int
        Repeated calibrations of the covariance check.
    frames : int
        Frames along the run.
    marker_side_mm, marker_height_mm : float
        The robot's marker [mm].
    seed : int
        Seed of the noise.
    """

    camera: CameraConstants
    truth: Calibration
    pixel_noise_px: float
    method: str
    repeats: int
    frames: int
    marker_side_mm: float
    marker_height_mm: float
    seed: int


def read_settings(settings: dict[str, Any]) -> VisionSettings:
    """Check the stage's settings and build the true camera.

    Parameters
    ----------
    settings : dict
        ``ctx.settings`` of the stage (the keys of :class:`VisionStageKeys`).

    Returns
    -------
    VisionSettings

    Raises
    ------
    ConfigError
        Naming ``run.vision.<key>`` and what was expected.
    """
    keys = read_table(VisionStageKeys, Table(settings, "run.vision"))
    try:
        camera = CameraConstants.from_toml(keys.camera)
    except (OSError, WmrOptError) as err:
        raise ConfigError(f"run.vision.camera: {err}") from None
    if not camera.width_px or not camera.height_px:
        raise ConfigError(f"run.vision.camera: {keys.camera} gives no image size "
                          f"(expected width_px and height_px)")
    truth = true_camera(camera, keys.f_mm, keys.kappa1_per_mm2, keys.T_mm, keys.R_deg)
    if not truth.world_to_camera(np.zeros((1, 3)))[0, 2] > 0:
        raise ConfigError(f"run.vision.T_mm: the floor origin must lie in front of the "
                          f"camera (expected Tz > 0), got {keys.T_mm!r}")
    return VisionSettings(camera, truth, keys.pixel_noise_px, keys.method, keys.repeats,
                          keys.frames, keys.marker_side_mm, keys.marker_height_mm, keys.seed)


def _parameter_rows(calib: Calibration, truth: Calibration) -> list[dict[str, Any]]:
    """Each calibrated parameter beside its truth, its 1-sigma and the paper's value."""
    def values(c: Calibration) -> list[float]:
        rx, ry, rz = (math.degrees(a) for a in c.rpy_rad)
        return [c.f_mm, c.kappa1_per_mm2, *c.T_mm.tolist(), rx, ry, rz]

    d = calib.diagnostics
    stds = [d.std("f_mm"), d.std("kappa1_per_mm2"), d.std("Tx_mm"), d.std("Ty_mm"),
            d.std("Tz_mm"), *(math.degrees(d.std(n)) for n in ("Rx_rad", "Ry_rad", "Rz_rad"))]
    rows = []
    for (name, unit, paper_key), ours, true, std in zip(PARAMETERS, values(calib), values(truth),
                                                  stds, strict=True):
        rows.append({"name": name, "unit": unit, "truth": true, "ours": ours, "std": std,
                     "error_sigma": (ours - true) / std if std > 0 else math.nan,
                     "paper": PAPER_TABLE1[paper_key][0]})
    return rows


def _table1(rows: list[dict[str, Any]], errors: dict[str, dict[str, float]]
            ) -> list[dict[str, Any]]:
    """The paper's Table 1 beside ours, as rows ``quantity, paper, ours, unit``."""
    out = [{"quantity": r["name"], "paper": r["paper"], "ours": r["ours"], "unit": r["unit"]}
           for r in rows]
    for plane in ("distorted", "undistorted"):
        for stat in ("mean", "std", "max"):
            out.append({"quantity": f"{plane} error {stat}",
                        "paper": PAPER_TABLE1[f"{plane} error {stat}"][0],
                        "ours": errors[plane][f"{stat}_px"], "unit": "px"})
    return out


def calibrate_view(s: VisionSettings
                   ) -> tuple[Calibration, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Render the calibration view, detect its corners, add the pixel noise, calibrate.

    Parameters
    ----------
    s : VisionSettings
        The stage's settings.

    Returns
    -------
    (calibration, world_mm, pixels_px, image, detected_px)
        Our calibration (with diagnostics), the corners' board points [mm], their measured
        pixels (detected plus noise) [px], the view, and the detected pixels before the
        noise [px].
    """
    image = render_chessboard_view(s.truth, BOARD_SQUARES, BOARD_SQUARE_MM, seed=s.seed)
    world, detected = view_corners(image, s.truth, BOARD_SQUARES, BOARD_SQUARE_MM)
    rng = np.random.default_rng(s.seed)
    pixels = detected + rng.normal(0.0, s.pixel_noise_px, detected.shape)
    calib = calibrate(world, pixels, s.camera, full=s.method == "full", free_centre=False,
                      fallback=False)
    if not isinstance(calib, Calibration) or calib.diagnostics is None:
        raise WmrOptError("the Tsai calibration returned no covariance")
    return calib, world, pixels, image, detected


def truth_record(truth: Calibration, camera_file: str) -> dict[str, Any]:
    """The true camera as the stage records it.

    Parameters
    ----------
    truth : Calibration
        The true camera.
    camera_file : str
        Its camera constants file (the record keeps the file's name).

    Returns
    -------
    dict
        ``camera_file``, ``f_mm``, ``kappa1_per_mm2``, ``T_mm`` and ``R_deg``.
    """
    return {"camera_file": Path(camera_file).name, "f_mm": truth.f_mm,
            "kappa1_per_mm2": truth.kappa1_per_mm2, "T_mm": truth.T_mm.tolist(),
            "R_deg": [math.degrees(a) for a in truth.rpy_rad]}


def _floor_std(calib: Calibration, s: VisionSettings) -> dict[str, Any]:
    """Predicted position std [mm] of a floor point over the image, three pixel noises."""
    width, height = frame_size(s.camera)
    u, v = np.meshgrid(np.linspace(0, width - 1, 33), np.linspace(0, height - 1, 25))
    pixels = np.column_stack([u.ravel(), v.ravel()])
    centre = np.array([[calib.Cx_px, calib.Cy_px]])
    out: dict[str, Any] = {"paper_pixel_std_px": PAPER_PIXEL_STD_PX,
                           "pixel_noise_px": s.pixel_noise_px}
    for name, sigma in (("calibration_only", 0.0), ("with_pixel_noise", s.pixel_noise_px),
                        ("with_paper_error", PAPER_PIXEL_STD_PX)):
        std = position_std_mm(calib, pixels, s.marker_height_mm, sigma)
        at_centre = float(position_std_mm(calib, centre, s.marker_height_mm, sigma)[0])
        out[name] = {"centre_mm": at_centre, "centre_per_coordinate_mm": at_centre / math.sqrt(2),
                     "median_mm": float(np.median(std)), "max_mm": float(std.max())}
    return out


def calibration_record(calib: Calibration, world: np.ndarray, pixels: np.ndarray,
                        s: VisionSettings, detected: np.ndarray) -> dict[str, Any]:
    """The calibration's numbers: parameters, image errors, Table 1, floor std, check."""
    true_px = s.truth.world_to_pixel(world)
    detection_rms = float(np.sqrt(np.mean(np.sum((detected - true_px) ** 2, axis=1))))
    dist, und = calib.error_stats(world, pixels)
    errors = {"distorted": dist.as_dict(), "undistorted": und.as_dict()}
    d = calib.diagnostics
    rows = _parameter_rows(calib, s.truth)
    # the covariance is s^2 (J^T J)^-1: its sigmas scale with the per-coordinate residual s
    sigma = math.sqrt(dist.sse_px2 / (2 * len(world) - len(d.parameter_names)))
    at_paper = {f"{r['name']}_std_at_paper_error_{r['unit']}":
                r["std"] * PAPER_PIXEL_STD_PX / sigma for r in rows if r["name"] in ("f", "Tz")}
    return {"calibration": {"method": d.method, "corners": int(len(world)),
                            "residual_std_px": sigma, **at_paper,
                            "pixel_noise_px": s.pixel_noise_px,
                            "view_detection_rms_px": detection_rms, "tilt_deg": d.tilt_deg,
                            "corr_f_Tz": d.corr_f_Tz, "condition_number": d.condition_number,
                            "degenerate": bool(d.degenerate), "warnings": list(d.warnings),
                            "board": {"squares": list(BOARD_SQUARES),
                                      "square_mm": BOARD_SQUARE_MM}},
            "parameters": rows, "image_errors": errors,
            "calibration_error_px": {k: dist.as_dict()[f"{k}_px"]
                                     for k in ("mean", "std", "max", "rms")},
            "table1": _table1(rows, errors), "floor_std_mm": _floor_std(calib, s),
            "covariance_check": check_covariance(world, detected, s.camera, s.truth,
                                                 s.pixel_noise_px, s.repeats, s.seed)
            if s.repeats > 0 else {}}
