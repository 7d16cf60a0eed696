"""The planner's section: map, visibility graph, shortest and smoothed path (paper Figs. 1-2).

The speed profile against its limits, a table of the plan's numbers, and the paper's
controller tracking the plan from rest to rest. Reads only the stage's data and figures.
"""

from __future__ import annotations

import logging
from typing import Any

from wmr_opt.report.run_sections.common import RunView, missing_section, table

logger = logging.getLogger(__name__)

TITLE = "The planner"

#: Rows of the limits table: data key -> quantity with its unit.
LIMIT_ROWS = {
    "speed_mps": "speed [m/s]",
    "accel_mps2": "tangential acceleration [m/s²]",
    "lateral_accel_mps2": "lateral acceleration [m/s²]",
    "wheel_speed_radps": "wheel speed, largest over the plants [rad/s]",
    "wheel_torque_Nm": "feed-forward wheel torque, largest over the plants [N m]",
}


def plan_table(data: dict[str, Any]) -> dict[str, list]:
    """The plan's numbers: lengths, duration, clearance, curvature, graph and time.

    Parameters
    ----------
    data : dict
        The plan stage's data.

    Returns
    -------
    dict
        One row (the ``table`` macro's format).
    """
    headers = ["shortest path [m]", "smoothed path [m]", "duration [s]",
               "min clearance [mm]", "max curvature [1/m]", "graph vertices", "graph edges",
               "plan time [s]"]
    row = [data["shortest_length_m"], data["smoothed_length_m"], data["duration_s"],
           1e3 * data["min_clearance_m"], data["max_curvature_per_m"],
           data["graph_vertices"], data["graph_edges"], data["plan_s"]]
    return table(headers, [row])


def limits_table(data: dict[str, Any]) -> dict[str, list]:
    """Peak of every profile quantity beside its limit.

    Parameters
    ----------
    data : dict
        The plan stage's data.

    Returns
    -------
    dict
        Rows: quantity, peak, limit, peak / limit [%]; the torque also against the usable
        part of its limit (what the timing bounds: the rest is kept for the switching terms).
    """
    rows = []
    for key, label in LIMIT_ROWS.items():
        entry = data["limits"][key]
        rows.append([label, entry["peak"], entry["limit"], 100.0 * entry["peak"] / entry["limit"]])
    torque = data["limits"]["wheel_torque_Nm"]
    rows.append(["the same against the usable part of the torque limit [N m]", torque["peak"],
                 torque["usable"], 100.0 * torque["peak"] / torque["usable"]])
    return table(["quantity", "peak", "limit", "peak / limit [%]"], rows)


def rest_table(rest: dict[str, Any]) -> dict[str, list]:
    """The rest-to-rest run's numbers.

    Parameters
    ----------
    rest : dict
        ``data["rest_to_rest"]``.

    Returns
    -------
    dict
        One row: errors [mm], peak torque and limit [N m], final speed [mm/s], times [s].
    """
    headers = ["max position error [mm]", "final position error [mm]",
               "peak wheel torque [N m]", "torque limit [N m]", "final speed [mm/s]",
               "arrived at [s]", "reference duration [s]", "simulated [s]"]
    row = [1e3 * rest["max_error_m"], 1e3 * rest["final_error_m"],
           rest["peak_wheel_torque_Nm"], rest["torque_limit_Nm"],
           1e3 * rest["final_speed_mps"], rest["arrived_at_s"], rest["reference_duration_s"],
           rest["duration_s"]]
    return table(headers, [row])


def _summary(data: dict[str, Any]) -> list[str]:
    rest = data["rest_to_rest"]
    return [f"- plan ({data['map_name']}): shortest path {data['shortest_length_m']:.3f} m, "
            f"smoothed {data['smoothed_length_m']:.3f} m ({data['smoothing']}), "
            f"{data['timing']['method']} timing {data['duration_s']:.2f} s, min clearance "
            f"{1e3 * data['min_clearance_m']:.2f} mm, max curvature "
            f"{data['max_curvature_per_m']:.2f} 1/m; visibility graph "
            f"{data['graph_vertices']} vertices / {data['graph_edges']} edges; planned in "
            f"{data['plan_s']:.1f} s",
            f"- rest to rest on the plan: max position error {1e3 * rest['max_error_m']:.3g} mm, "
            f"final {1e3 * rest['final_error_m']:.3g} mm, peak wheel torque "
            f"{rest['peak_wheel_torque_Nm']:.3g} N m (limit {rest['torque_limit_Nm']:g} N m), "
            f"final speed {1e3 * rest['final_speed_mps']:.3g} mm/s, arrived at "
            f"{rest['arrived_at_s']:.2f} s"]


def section(view: RunView) -> dict[str, Any]:
    """The planner's section.

    Parameters
    ----------
    view : RunView
        The run.

    Returns
    -------
    dict
        ``title``, ``anchor``, ``template``, ``summary``, the tables ``plan_table``,
        ``limits_table``, ``rest_table``, the ``figures`` and what the text says
        (``map_name``, ``growth_mm``, ``smoothing``, ``curvature_bound``, ``timing``,
        ``collision_free``, ``rest``).
    """
    data = view.data("plan")
    if data is None:
        return missing_section(view, "plan", TITLE)
    timing = data["timing_table"]
    return {"title": TITLE, "anchor": "plan", "template": "run/plan.html",
            "map_name": data["map_name"], "map_file": data["map"],
            "growth_mm": 1e3 * data["growth_m"], "smoothing": data["smoothing"],
            "collision_free": data["collision_free"], "timing": timing,
            "curvature_bound": data["max_curvature_bound_per_m"],
            "timing_report": data["timing"],
            "binding": [k for k, v in data["timing"].get("binding", {}).items() if v],
            "plan_table": plan_table(data), "limits_table": limits_table(data),
            "rest_table": rest_table(data["rest_to_rest"]), "rest": data["rest_to_rest"],
            "figures": data["figures"], "summary": _summary(data)}
