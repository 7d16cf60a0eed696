"""Stage ``vision``: calibrate the paper's camera from a view it renders, then localise the robot.

The stage only orchestrates; the work is in :mod:`wmr_opt.vision`:

1. :mod:`wmr_opt.vision.stage_calibration` checks ``run.vision``, renders the calibration
   view of the true camera (the paper's), calibrates it by Tsai's method with the
   covariance, and checks that covariance by repeated calibrations
   (:mod:`wmr_opt.vision.stage_check`).
2. :mod:`wmr_opt.vision.stage_localise` renders frames of the robot's ArUco marker at
   ``frames`` instants of the nominal ideal-loop run, mapped into the camera's view, and
   localises the marker with our calibration and with the true camera.
3. :mod:`wmr_opt.vision.stage_figures` draws the figures.
"""

from __future__ import annotations

import logging
from typing import Any

import cv2

from wmr_opt.pipeline.context import StageContext, StageSkippedError
from wmr_opt.vision import stage_figures
from wmr_opt.vision.stage_calibration import (
    calibrate_view,
    calibration_record,
    read_settings,
    truth_record,
)
from wmr_opt.vision.stage_localise import localise_run

logger = logging.getLogger(__name__)


def run(ctx: StageContext) -> dict[str, Any]:
    """Calibrate the camera from its rendered view and localise the robot along the run.

    Parameters
    ----------
    ctx : StageContext
        The stage; needs the ``simulate`` stage's ideal-loop trace.

    Returns
    -------
    dict
        ``truth``, ``calibration``, ``parameters`` (name, unit, truth, ours, std,
        error_sigma, paper), ``image_errors`` (distorted and undistorted image plane:
        ``mean_px``, ``std_px``, ``max_px``, ``sse_px2``, ``rms_px``),
        ``calibration_error_px`` (the distorted plane's ``mean``, ``std``, ``max``, ``rms``
        [px], as Table 1's first block), ``table1``, ``floor_std_mm``,
        ``localisation`` (mapping, frames, RMS and max errors), ``figures`` and ``files``
        (paths relative to OUT).
    """
    s = read_settings(ctx.settings)
    trace_rel = (ctx.results.get("simulate") or {}).get("ideal", {}).get("trace")
    if not trace_rel or not (ctx.out / trace_rel).is_file():
        raise StageSkippedError("no nominal run to localise along (the simulate stage has "
                                "no ideal-loop trace)")
    calib, world, pixels, view, detected = calibrate_view(s)
    cv2.imwrite(str(ctx.folder / "calibration_view.png"), view)
    calib.save(ctx.folder / "calibration.toml")
    data = {"truth": truth_record(s.truth, ctx.settings["camera"]),
            **calibration_record(calib, world, pixels, s, detected)}
    p = {r["name"]: r for r in data["parameters"]}
    ctx.say(f"calibrated from {len(world)} corners: f {p['f']['ours']:.3f} +- "
            f"{p['f']['std']:.3f} mm (true {p['f']['truth']:g}), Tz {p['Tz']['ours']:.1f} +- "
            f"{p['Tz']['std']:.1f} mm, residual RMS "
            f"{data['calibration_error_px']['rms']:.3f} px")
    loc, frame, corners = localise_run(s.truth, calib, ctx.out / trace_rel, frames=s.frames,
                                       side_mm=s.marker_side_mm,
                                       height_mm=s.marker_height_mm, seed=s.seed)
    cv2.imwrite(str(ctx.folder / "robot_frame.png"), frame)
    data["localisation"] = loc
    ctx.say(f"localised {len(loc['frames'])} frames: position error RMS "
            f"{loc['position_error_rms_mm']:.3f} mm (predicted std "
            f"{loc['predicted_position_std_rms_mm']:.3f} mm), heading "
            f"{loc['heading_error_rms_deg']:.3f} deg")
    figures = stage_figures.draw_all(ctx.folder, s.truth, calib, world, pixels, view,
                                      frame, corners, loc, s.pixel_noise_px)
    data["figures"] = {k: ctx.rel(v) for k, v in figures.items()}
    data["files"] = {"calibration": ctx.rel(ctx.folder / "calibration.toml"),
                     "calibration_view": ctx.rel(ctx.folder / "calibration_view.png"),
                     "robot_frame": ctx.rel(ctx.folder / "robot_frame.png")}
    return data
