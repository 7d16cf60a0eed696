"""Does the calibration's covariance tell the truth? Repeated calibrations (stage ``vision``).

The view's detected corners are given fresh pixel noise ``repeats`` times and calibrated by
each method; for a covariance that states the uncertainty correctly, the errors of f, Tz
and kappa1 in units of their own sigma have an RMS of about 1, and so does the RMS floor
error over the image divided by the predicted RMS std.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from wmr_opt.vision.localize import pixel_to_floor, position_std_mm
from wmr_opt.vision.model import Calibration
from wmr_opt.vision.sensor import CameraConstants
from wmr_opt.vision.stage_scenes import frame_size
from wmr_opt.vision.tsai import calibrate

logger = logging.getLogger(__name__)

#: (record key, parameter-vector index, covariance name) of the checked parameters.
CHECKED = (("f", 6, "f_mm"), ("Tz", 5, "Tz_mm"), ("kappa1", 7, "kappa1_per_mm2"))


def check_covariance(world_mm: np.ndarray, detected_px: np.ndarray, camera: CameraConstants,
                     truth: Calibration, pixel_noise_px: float, repeats: int, seed: int
                     ) -> dict[str, dict[str, Any]]:
    """Calibrate ``repeats`` times with fresh noise by both methods and score the sigmas.

    Parameters
    ----------
    world_mm : ndarray, shape (N, 3)
        The board points [mm].
    detected_px : ndarray, shape (N, 2)
        Their detected pixels, before the noise [px].
    camera : CameraConstants
        Sensor constants.
    truth : Calibration
        The true camera.
    pixel_noise_px : float
        Noise per coordinate [px].
    repeats : int
        Calibrations per method (noise seeds ``seed + 1 ... seed + repeats``).
    seed : int
        The stage's seed.

    Returns
    -------
    dict
        Method (``basic``, ``full``) -> ``repeats``, ``<p>_z_rms`` (RMS of (estimate - true)
        / sigma for f, Tz, kappa1; NaN for one held fixed), ``f_spread_mm`` (std of f over
        the repeats), ``f_sigma_mean_mm`` (mean stated sigma of f) and
        ``floor_error_ratio_rms`` (RMS over the repeats of the RMS floor error over the
        image / the predicted RMS std).
    """
    width, height = frame_size(camera)
    u, v = np.meshgrid(np.linspace(0, width - 1, 9), np.linspace(0, height - 1, 7))
    pixels = np.column_stack([u.ravel(), v.ravel()])
    true_floor = pixel_to_floor(truth, pixels)
    x_true = truth.parameter_vector
    out: dict[str, dict[str, Any]] = {}
    for method in ("basic", "full"):
        z: dict[str, list[float]] = {name: [] for name, _, _ in CHECKED}
        f_values, f_sigmas, ratios = [], [], []
        for k in range(repeats):
            rng = np.random.default_rng(seed + 1 + k)
            calib = calibrate(world_mm, detected_px + rng.normal(0.0, pixel_noise_px,
                                                                 detected_px.shape),
                              camera, full=method == "full", free_centre=False,
                              fallback=False)
            d = calib.diagnostics
            x = calib.parameter_vector
            for name, index, cov_name in CHECKED:
                if d.std(cov_name) > 0:  # 0: held fixed (a camera file with f_mm)
                    z[name].append((x[index] - x_true[index]) / d.std(cov_name))
            f_values.append(calib.f_mm)
            f_sigmas.append(d.std("f_mm"))
            err = np.hypot(*(pixel_to_floor(calib, pixels) - true_floor).T)
            pred = position_std_mm(calib, pixels)
            ratios.append(math.sqrt(np.mean(err ** 2) / np.mean(pred ** 2)))
        out[method] = {"repeats": repeats,
                       **{f"{n}_z_rms": float(np.sqrt(np.mean(np.square(z[n]))))
                          if z[n] else math.nan for n in z},
                       "f_spread_mm": float(np.std(f_values, ddof=1)) if repeats > 1 else 0.0,
                       "f_sigma_mean_mm": float(np.mean(f_sigmas)),
                       "floor_error_ratio_rms": float(np.sqrt(np.mean(np.square(ratios))))}
    return out
