"""The section of stage ``vision``: calibration of the paper's camera and localisation.

The calibrated parameters with their 1-sigma beside the true camera and the paper's Table 1,
the image errors, the rendered view and the residual vectors, the floor-error map, and the
localisation errors of the frames along the run. Everything comes from
``OUT/vision/result.json`` and the figures the stage drew.
"""

from __future__ import annotations

import logging
import math
from typing import Any

from wmr_opt.report.run_sections.common import RunView, missing_section, table

logger = logging.getLogger(__name__)

TITLE = "Calibration and localisation"

#: Rows of the localisation summary: (label, unit, key stem of the record).
LOCALISATION_ROWS = (("position error, our calibration", "mm", "position_error", "mm"),
                     ("position error, true camera (detection only)", "mm",
                      "detection_position_error", "mm"),
                     ("predicted position std (calibration)", "mm", "predicted_position_std",
                      "mm"),
                     ("heading error, our calibration", "deg", "heading_error", "deg"),
                     ("heading error, true camera (detection only)", "deg",
                      "detection_heading_error", "deg"),
                     ("predicted heading std (calibration)", "deg", "predicted_heading_std",
                      "deg"))

#: Columns of the per-frame table: (header, key).
FRAME_COLUMNS = (("t [s]", "t_s"), ("x true [mm]", "x_true_mm"), ("y true [mm]", "y_true_mm"),
                 ("heading true [deg]", "heading_true_deg"),
                 ("position error [mm]", "position_error_mm"),
                 ("heading error [deg]", "heading_error_deg"),
                 ("true camera: position error [mm]", "detection_position_error_mm"),
                 ("predicted std [mm]", "predicted_position_std_mm"),
                 ("predicted heading std [deg]", "predicted_heading_std_deg"))


def _num(value: float | None) -> float:
    """A stored number; the store writes NaN (e.g. the z-score of a fixed f) as null."""
    return math.nan if value is None else value


def _parameter_table(data: dict[str, Any]) -> dict[str, list]:
    rows = [[r["name"], r["unit"], r["truth"], r["ours"], r["std"], _num(r["error_sigma"]),
             r["paper"]] for r in data["parameters"]]
    return table(["parameter", "unit", "true camera", "our calibration", "± 1σ",
                  "(ours − true) / σ", "paper (Table 1)"], rows)


def _error_table(data: dict[str, Any]) -> dict[str, list]:
    paper = {r["quantity"]: r["paper"] for r in data["table1"]}
    errors = data["image_errors"]
    rows = []
    for stat in ("mean", "std", "max", "rms"):
        rows.append([stat, paper.get(f"distorted error {stat}", float("nan")),
                     errors["distorted"][f"{stat}_px"],
                     paper.get(f"undistorted error {stat}", float("nan")),
                     errors["undistorted"][f"{stat}_px"]])
    return table(["statistic", "paper, distorted [px]", "ours, distorted [px]",
                  "paper, undistorted [px]", "ours, undistorted [px]"], rows)


def _floor_table(floor: dict[str, Any]) -> dict[str, list]:
    cases = (("calibration only", 0.0, "calibration_only"),
             ("calibration + detection noise", floor["pixel_noise_px"], "with_pixel_noise"),
             ("calibration + the paper's image error", floor["paper_pixel_std_px"],
              "with_paper_error"))
    rows = [[label, sigma, floor[key]["centre_mm"], floor[key]["centre_per_coordinate_mm"],
             floor[key]["median_mm"], floor[key]["max_mm"]] for label, sigma, key in cases]
    return table(["floor point located with", "pixel std per coordinate [px]",
                  "std at the image centre [mm]", "per coordinate at the centre [mm]",
                  "median over the image [mm]", "max over the image [mm]"], rows)


def _check_table(check: dict[str, Any]) -> dict[str, list]:
    rows = [[method, c["repeats"], _num(c["f_z_rms"]), _num(c["Tz_z_rms"]),
             _num(c["kappa1_z_rms"]), c["f_spread_mm"], c["f_sigma_mean_mm"],
             _num(c["floor_error_ratio_rms"])] for method, c in check.items()]
    return table(["method", "calibrations", "RMS (f − true) / σ", "RMS (Tz − true) / σ",
                  "RMS (κ1 − true) / σ", "spread of f [mm]", "mean stated σ of f [mm]",
                  "RMS floor error / predicted"], rows)


def _check_precision(check: dict[str, Any]) -> float:
    """Relative scatter of an RMS of ``n`` standard normal z-scores, ``1 / sqrt(2 n)``."""
    n = max((c["repeats"] for c in check.values()), default=0)
    return 1 / math.sqrt(2 * n) if n > 0 else math.nan


def _localisation_table(loc: dict[str, Any]) -> dict[str, list]:
    rows = [[label, unit, loc[f"{stem}_rms_{u}"], loc[f"{stem}_max_{u}"]]
            for label, unit, stem, u in LOCALISATION_ROWS]
    return table(["quantity", "unit", "RMS over the frames", "max"], rows)


def _summary(data: dict[str, Any]) -> list[str]:
    p = {r["name"]: r for r in data["parameters"]}
    err = data["image_errors"]["distorted"]
    cal = data["calibration"]
    floor = data["floor_std_mm"]
    loc = data["localisation"]
    return [
        f"- calibration ({cal['method']}, {cal['corners']} corners, "
        f"{cal['pixel_noise_px']:g} px noise): f = {p['f']['ours']:.3f} ± "
        f"{p['f']['std']:.3f} mm (true {p['f']['truth']:g}), kappa1 = "
        f"{p['kappa1']['ours']:.3g} ± {p['kappa1']['std']:.2g} 1/mm² (true "
        f"{p['kappa1']['truth']:g}), T = ({p['Tx']['ours']:.2f}, {p['Ty']['ours']:.2f}, "
        f"{p['Tz']['ours']:.1f} ± {p['Tz']['std']:.1f}) mm; "
        + (f"corr(f, Tz) = {cal['corr_f_Tz']:.4f}" if cal["corr_f_Tz"] is not None
           else "f held fixed") + f" at a target tilt of {cal['tilt_deg']:.1f} deg",
        f"- image residual: mean {err['mean_px']:.3f} px, RMS {err['rms_px']:.3f} px "
        f"(paper's Table 1: mean {_paper(data, 'distorted error mean'):.4g} px)",
        f"- floor error (predicted std of a floor point at the image centre): "
        f"{floor['calibration_only']['centre_mm']:.3f} mm from the calibration, "
        f"{floor['with_pixel_noise']['centre_mm']:.3f} mm with {floor['pixel_noise_px']:g} px "
        f"detection noise, {floor['with_paper_error']['centre_mm']:.2f} mm at the paper's "
        f"image error",
        f"- localisation over {len(loc['frames'])} frames: position error RMS "
        f"{loc['position_error_rms_mm']:.3f} mm (max {loc['position_error_max_mm']:.3f}), "
        f"heading RMS {loc['heading_error_rms_deg']:.3f} deg (max "
        f"{loc['heading_error_max_deg']:.3f}); predicted std from the calibration "
        f"{loc['predicted_position_std_rms_mm']:.3f} mm, {loc['predicted_heading_std_rms_deg']:.3f}"
        f" deg; the true camera's (detection only) {loc['detection_position_error_rms_mm']:.3f}"
        f" mm",
    ]


def _paper(data: dict[str, Any], quantity: str) -> float:
    return next(r["paper"] for r in data["table1"] if r["quantity"] == quantity)


def section(view: RunView) -> dict[str, Any]:
    """The calibration and localisation section.

    Parameters
    ----------
    view : RunView
        The run.

    Returns
    -------
    dict
        ``title``, ``anchor``, ``template``, ``summary`` and what ``run/vision.html``
        prints: ``truth``, ``calibration``, ``mapping``, ``localisation`` (the record
        without its frames), the tables ``parameters``, ``errors``, ``check``, ``floor``,
        ``localisation_table``, ``frames`` and the figure paths ``figures``, ``files``.
    """
    data = view.data("vision")
    if data is None:
        return missing_section(view, "vision", TITLE)
    loc = data["localisation"]
    frames = table([h for h, _ in FRAME_COLUMNS],
                   [[r[k] for _, k in FRAME_COLUMNS] for r in loc["frames"]])
    return {"title": TITLE, "anchor": "vision", "template": "run/vision.html",
            "truth": data["truth"], "calibration": data["calibration"],
            "floor_std": data["floor_std_mm"], "mapping": loc["mapping"],
            "localisation": {k: v for k, v in loc.items() if k != "frames"},
            "frame_count": len(loc["frames"]),
            "parameters": _parameter_table(data), "errors": _error_table(data),
            "floor": _floor_table(data["floor_std_mm"]),
            "check": _check_table(data["covariance_check"]),
            "check_precision": _check_precision(data["covariance_check"]),
            "localisation_table": _localisation_table(loc), "frames": frames,
            "figures": data["figures"], "files": data["files"], "summary": _summary(data)}
