"""Stage plan: the shortest path on the map, smoothed, timed, and tracked from rest to rest.

What ``wmr-opt plan MAP --timing optimal --scenario SCENARIO`` does: the obstacles grown
by the robot's footprint, the visibility graph, Dijkstra's shortest path, its verified
curvature-continuous smoothing, and (``timing = "optimal"``) the minimum-time profile
within the limits of the map's ``[timing]`` table, with the stage's wheel-torque limit
over every vertex of the scenario's uncertainty box. Then the paper's controller tracks
that reference from rest to rest (:mod:`wmr_opt.pipeline.stages.plan_rest`).

Writes the figures (map and graph, the profile against its limits, the tracking run),
``path.npz`` (the shortest polyline, the smoothed path sampled every
:data:`PATH_SPACING_M`, the reference and the tracking run over time) and
``rest_to_rest.toml``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from wmr_opt.errors import ConfigError
from wmr_opt.model.params import RobotParams, UncertaintyBox
from wmr_opt.pipeline.context import StageContext
from wmr_opt.pipeline.stages.plan_rest import build_rest_scenario, rest_metrics, rest_scenario_table
from wmr_opt.planning.geometry import PlanningMap, load_map
from wmr_opt.planning.pipeline import PlanResult, plan_reference
from wmr_opt.planning.timing import (
    TIMING_METHODS,
    PlanTiming,
    TimingReport,
    timing_plants,
)
from wmr_opt.report.plan_figures import (
    plot_plan,
    plot_rest_to_rest,
    plot_timing_limits,
    profile_curves,
)
from wmr_opt.sim.scenario import scenario_from_dict

logger = logging.getLogger(__name__)

#: Spacing of the smoothed path's samples in ``path.npz`` [m].
PATH_SPACING_M = 0.002
#: About how many samples of the tracking run ``path.npz`` keeps (every k-th).
RUN_SAMPLES = 4000


def _check_settings(settings: dict[str, Any]) -> None:
    """Values the spec's types do not check, each error naming ``run.plan.<key>``."""
    if settings["timing"] not in TIMING_METHODS:
        raise ConfigError(f"run.plan.timing: expected one of {', '.join(TIMING_METHODS)}, "
                          f"got {settings['timing']!r}")
    limit = settings["wheel_torque_limit_Nm"]
    if not (math.isfinite(limit) and limit > 0):
        raise ConfigError(f"run.plan.wheel_torque_limit_Nm: expected a positive torque in "
                          f"N m, got {limit!r}")
    if not (math.isfinite(settings["settle_s"]) and settings["settle_s"] >= 0):
        raise ConfigError(f"run.plan.settle_s: expected a time >= 0 s, got "
                          f"{settings['settle_s']!r}")
    if settings["grid_points"] != 0 and settings["grid_points"] < 3:
        raise ConfigError(f"run.plan.grid_points: expected 0 (the map's) or an integer >= 3, "
                          f"got {settings['grid_points']!r}")
    if not Path(settings["map"]).is_file():
        raise ConfigError(f"run.plan.map: no such map file {settings['map']}")


def _timing(planning_map: PlanningMap, settings: dict[str, Any]) -> PlanTiming:
    """The map's ``[timing]`` (or the defaults) with the stage's method, limit and grid."""
    base = planning_map.timing or PlanTiming()
    limits = dataclasses.replace(base.limits,
                                 wheel_torque_limit_Nm=float(settings["wheel_torque_limit_Nm"]))
    grid = settings["grid_points"] or base.grid_points
    return dataclasses.replace(base, method=settings["timing"], limits=limits, grid_points=grid)


def plan_and_time(planning_map: PlanningMap, timing: PlanTiming, robot: RobotParams,
                  box: UncertaintyBox) -> tuple[PlanResult, TimingReport, float]:
    """Plan, smooth and time the map as a ``plan`` reference does (:func:`plan_reference`).

    Parameters
    ----------
    planning_map : PlanningMap
        The map.
    timing : PlanTiming
        Method, grid and limits.
    robot, box : RobotParams, UncertaintyBox
        The plants whose wheel torques an optimal timing bounds.

    Returns
    -------
    tuple
        The plan (its trajectory timed), the timing's report, and the wall time [s].
    """
    t0 = time.perf_counter()
    result, report = plan_reference(planning_map, timing, robot, box)
    return result, report, time.perf_counter() - t0


def _peaks(curves: dict[str, np.ndarray], timing: PlanTiming) -> dict[str, dict[str, float]]:
    """Largest value of each profile quantity beside its limit."""
    lim = timing.limits
    torque = max(np.max(np.abs(curves["torque_low_Nm"])),
                 np.max(np.abs(curves["torque_high_Nm"])))
    return {
        "speed_mps": {"peak": float(np.max(curves["speed_mps"])), "limit": lim.max_speed_mps},
        "accel_mps2": {"peak": float(np.max(np.abs(curves["accel_mps2"]))),
                       "limit": lim.max_accel_mps2},
        "lateral_accel_mps2": {"peak": float(np.max(np.abs(curves["lateral_mps2"]))),
                               "limit": lim.max_lateral_accel_mps2},
        "wheel_speed_radps": {"peak": float(np.max(curves["wheel_speed_worst_radps"])),
                              "limit": lim.wheel_speed_limit_radps},
        "wheel_torque_Nm": {"peak": float(torque), "limit": lim.wheel_torque_limit_Nm,
                            "usable": (1.0 - lim.torque_reserve) * lim.wheel_torque_limit_Nm},
    }


def _plan_data(result: PlanResult, report: TimingReport, plan_s: float) -> dict[str, Any]:
    """The plan's numbers (lengths, duration, clearance, curvature, graph, times)."""
    check, graph = result.smoothed.check, result.planner.graph
    return {"map_name": result.map.name, "shortest_length_m": result.shortest.length_m,
            "shortest_points": len(result.shortest.points),
            "smoothed_length_m": check.length_m, "smoothing": result.smoothed.method,
            "duration_s": result.trajectory.duration_s,
            "min_clearance_m": check.min_clearance_m, "growth_m": result.free.growth_m,
            "collision_free": bool(check.collision_free),
            "max_curvature_per_m": check.max_curvature_per_m,
            "max_curvature_bound_per_m": result.map.max_curvature_per_m,
            "max_curvature_rate_per_m2": check.max_curvature_rate_per_m2,
            "graph_vertices": int(graph.n_nodes), "graph_edges": int(graph.n_edges),
            "graph_build_s": graph.build_s, "query_s": result.shortest.query_s,
            "plan_s": plan_s, "timing": report.as_dict()}


def _save_paths(result: PlanResult, series: dict[str, np.ndarray], folder: Path) -> Path:
    """``path.npz``: shortest polyline, smoothed path samples, tracking run (thinned)."""
    path = result.smoothed.path
    s = np.linspace(0.0, path.length_m, max(2, int(np.ceil(path.length_m / PATH_SPACING_M))))
    xy = path.evaluate(s)[0]
    out = folder / "path.npz"
    step = max(1, len(series["t_s"]) // RUN_SAMPLES)
    np.savez_compressed(out, shortest_m=result.shortest.points, smoothed_s_m=s,
                        smoothed_x_m=xy[..., 0], smoothed_y_m=xy[..., 1],
                        **{f"run_{k}": v[::step] for k, v in series.items()})
    return out


def _robot_and_box(ctx: StageContext) -> tuple[RobotParams, UncertaintyBox]:
    """The scenario's nominal robot and uncertainty box (the plants of the timing)."""
    raw = ctx.spec.scenario_tables(drop=("samples",))
    scenario = scenario_from_dict(raw, base_dir=ctx.spec.scenario_file.parent)
    return scenario.nominal, scenario.uncertainty


def run(ctx: StageContext) -> dict[str, Any]:
    """Plan, smooth and time the map; draw it; track it from rest to rest.

    Parameters
    ----------
    ctx : StageContext
        The stage.

    Returns
    -------
    dict
        The plan's numbers (:func:`_plan_data`), ``limits`` (peak and limit of the speed,
        accelerations, wheel speed and torque), ``timing_table`` (the resolved timing),
        ``rest_to_rest`` (the tracking run's numbers and scenario file), ``figures``
        (``plan``, ``limits``, ``rest_to_rest``) and ``paths`` (``path.npz``), paths
        relative to OUT.
    """
    settings = ctx.settings
    _check_settings(settings)
    planning_map = load_map(settings["map"])
    timing = _timing(planning_map, settings)
    robot, box = _robot_and_box(ctx)
    plants = timing_plants(robot, box, timing.nominal)
    result, report, plan_s = plan_and_time(planning_map, timing, robot, box)
    data = _plan_data(result, report, plan_s)
    ctx.say(f"{data['graph_vertices']} vertices, shortest {data['shortest_length_m']:.3f} m, "
            f"smoothed {data['smoothed_length_m']:.3f} m, {timing.method} timing "
            f"{data['duration_s']:.2f} s (planned in {plan_s:.1f} s)")
    curves = profile_curves(result.trajectory, plants, robot, timing.limits)
    plot_plan(result, ctx.folder / "plan.png")
    plot_timing_limits(curves, timing.limits, len(plants), ctx.folder / "limits.png")
    start_heading = float(result.trajectory.evaluate(np.array([0.0])).phi[0][0])
    raw = rest_scenario_table(ctx.spec.scenario_file, planning_map, timing, start_heading,
                              settings, result.trajectory.duration_s + settings["settle_s"])
    scenario, scenario_path = build_rest_scenario(raw, ctx.folder, result.trajectory)
    rest, series = rest_metrics(scenario)
    plot_rest_to_rest(result, series, rest["torque_limit_Nm"], ctx.folder / "rest_to_rest.png")
    ctx.say(f"rest to rest: max error {1e3 * rest['max_error_m']:.2f} mm, final "
            f"{1e3 * rest['final_error_m']:.2f} mm, peak torque "
            f"{rest['peak_wheel_torque_Nm']:.2f} N m")
    paths = _save_paths(result, series, ctx.folder)
    return {**data, "map": str(settings["map"]), "limits": _peaks(curves, timing),
            "timing_table": timing.values(),
            "rest_to_rest": {**rest, "scenario": ctx.rel(scenario_path)},
            "figures": {k: ctx.rel(ctx.folder / f"{k}.png")
                        for k in ("plan", "limits", "rest_to_rest")},
            "paths": ctx.rel(paths)}
