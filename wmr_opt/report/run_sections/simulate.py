"""The nominal run's section: the paper's Figs. 11-19 in both loops, side by side.

The ideal loop and, beside it, the same run in the camera loop, with a table of metrics.
"""

from __future__ import annotations

import logging
from typing import Any

from wmr_opt.report.run_sections.common import RunView, missing_section, table
from wmr_opt.report.units import shown
from wmr_opt.sim.measurement import describe_loop
from wmr_opt.sim.metrics import METRIC_NAMES

logger = logging.getLogger(__name__)

TITLE = "The nominal run"

#: Figures shown side by side (stem -> caption).
FIGURES = {
    "path": "Path of the axle midpoint (paper Fig. 10)",
    "fig11_tracking_errors": "Tracking errors (Fig. 11)",
    "fig12_tracking_errors_4s": "Tracking errors, first 4 s (Fig. 12)",
    "fig13_s1": "Sliding surface s1 (Fig. 13)",
    "fig14_s2": "Sliding surface s2 (Fig. 14)",
    "fig15_linear_velocity": "Linear velocity (Fig. 15)",
    "fig16_angular_velocity": "Angular velocity (Fig. 16)",
    "fig17_angular_velocity_6s": "Angular velocity, first 6 s (Fig. 17)",
    "fig18_wheel_speeds": "Wheel speeds (Fig. 18)",
    "fig19_wheel_speeds_6s": "Wheel speeds, first 6 s (Fig. 19)",
    "wheel_torques": "Wheel torques",
    "estimate_errors": "Estimate errors (camera loop)",
}


def section(view: RunView) -> dict[str, Any]:
    """The nominal run in both loops.

    Parameters
    ----------
    view : RunView
        The run.

    Returns
    -------
    dict
    """
    data = view.data("simulate")
    if data is None:
        return missing_section(view, "simulate", TITLE)
    loops = [k for k in ("ideal", "camera") if k in data]
    rows = [[sh.quantity, sh.unit, *[sh.value(data[k]["metrics"].get(name)) for k in loops],
             name] for name, sh in ((n, shown(n)) for n in METRIC_NAMES)]
    pairs = [{"caption": cap, "files": [data[k]["figures"].get(stem) for k in loops]}
             for stem, cap in FIGURES.items()
             if any(data[k]["figures"].get(stem) for k in loops)]
    ideal, camera = data["ideal"]["metrics"], data.get("camera", {}).get("metrics", {})
    summary = [f"- ideal loop: max error after settling {1e3 * ideal['max_error_m']:.3g} mm, "
               f"RMS {1e3 * ideal['rms_error_m']:.3g} mm, peak torque "
               f"{ideal['peak_wheel_torque_Nm']:.3g} N m"]
    if camera:
        summary.append(f"- camera loop: max error after settling "
                       f"{1e3 * camera['max_error_m']:.3g} mm, RMS "
                       f"{1e3 * camera['rms_error_m']:.3g} mm")
    return {"title": TITLE, "anchor": "simulate", "template": "run/simulate.html",
            "loops": [data[k]["title"] for k in loops],
            "loop_texts": [describe_loop(data[k]["loop"]) for k in loops],
            "table": table(["quantity", "unit", *[data[k]["title"] for k in loops],
                            "key in metrics.json (SI)"], rows),
            "pairs": pairs, "summary": summary}
