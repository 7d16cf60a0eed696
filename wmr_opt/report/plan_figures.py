"""Figures of a plan: the map and its visibility graph, the speed profile against its limits.

:func:`plot_plan` and :func:`plot_speed_profile` draw the figures of ``wmr-opt plan --plot``;
:func:`plot_timing_limits` (speed, acceleration, wheel speeds and wheel torques against
their limits) and :func:`plot_rest_to_rest` (a tracking run on the map) those of the run
report's planner section. matplotlib is imported when a figure is drawn, so importing this
module (and the CLI) stays cheap.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from wmr_opt.model.params import PlantBatch, RobotParams
from wmr_opt.planning.pipeline import PlanResult
from wmr_opt.planning.timing import sample_profile, speed_bounds, torque_envelope
from wmr_opt.planning.topp import TimingLimits

logger = logging.getLogger(__name__)

#: Samples of a profile figure along the trajectory.
PROFILE_SAMPLES = 2000


def _pyplot() -> Any:
    """The pyplot module of matplotlib, on the Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, out: Path) -> None:
    """Save ``fig`` to ``out`` atomically (format from the suffix, PNG without) and close it."""
    plt = _pyplot()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp" + out.suffix)
    fig.savefig(tmp, dpi=150, format=out.suffix.lstrip(".") or "png")
    plt.close(fig)
    tmp.replace(out)


def draw_map(ax: Any, result: PlanResult, graph: bool = True) -> None:
    """Draw the map's bounds, grown and raw obstacles, start, goal (and the graph) on ``ax``.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Target axes (equal aspect, axes in m).
    result : PlanResult
        The plan.
    graph : bool
        Also draw the visibility graph's edges.
    """
    import shapely
    from matplotlib.collections import LineCollection

    xmin, ymin, xmax, ymax = result.map.bounds
    ax.plot([xmin, xmax, xmax, xmin, xmin], [ymin, ymin, ymax, ymax, ymin], "k-", lw=1)
    for k, grown in enumerate(result.free.grown):
        for part in shapely.get_parts(grown):
            gx, gy = part.exterior.xy
            ax.fill(gx, gy, color="0.85", zorder=1, label="grown obstacle" if k == 0 else None)
    for k, raw in enumerate(result.free.raw):
        rx, ry = raw.exterior.xy
        ax.fill(rx, ry, color="0.45", zorder=2, label="obstacle" if k == 0 else None)
    g = result.planner.graph
    if graph and g.n_edges:
        seg = np.stack([g.nodes[g.edge_i], g.nodes[g.edge_j]], axis=1)
        ax.add_collection(LineCollection(seg, colors="tab:blue", linewidths=0.3, alpha=0.4,
                                         zorder=3, label="visibility graph"))
    ax.plot(*result.map.start, "ks", zorder=6)
    ax.plot(*result.map.goal, "k*", ms=10, zorder=6)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def plot_plan(result: PlanResult, out: Path) -> None:
    """Draw the map, grown obstacles, visibility graph, shortest path and trajectory.

    Parameters
    ----------
    result : PlanResult
        The plan (its trajectory is drawn as the smoothed path).
    out : pathlib.Path
        PNG or SVG file (written atomically).
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 6))
    draw_map(ax, result)
    pts = result.shortest.points
    ax.plot(pts[:, 0], pts[:, 1], "o-", color="tab:red", lw=1.2, ms=3, zorder=4,
            label=f"shortest path ({result.shortest.length_m:.3f} m)")
    t = np.linspace(0.0, result.trajectory.duration_s, 800)
    ref = result.trajectory.evaluate(t)
    ax.plot(ref.x[0], ref.y[0], "-", color="tab:green", lw=1.5, zorder=5,
            label=f"smoothed ({result.smoothed.method}, {result.smoothed.check.length_m:.3f} m)")
    ax.set_title("Visibility graph, Dijkstra shortest path and smoothed trajectory")
    ax.legend(loc="best", fontsize=8)
    _save(fig, out)


def _profile_times(duration_s: float) -> np.ndarray:
    """The sample times of :func:`sample_profile` at :data:`PROFILE_SAMPLES` samples [s]."""
    period = duration_s / PROFILE_SAMPLES
    return np.append(np.arange(0.0, duration_s, period), duration_s)


def plot_speed_profile(result: PlanResult, limits: TimingLimits, plants: PlantBatch,
                       robot: RobotParams, out: Path) -> None:
    """Draw the optimal speed profile with its bounds and the feed-forward wheel torques.

    Top: speed against arc length [m/s] with the speed limit, the lateral-acceleration
    bound ``sqrt(a_lat / |kappa|)`` and the wheel-speed bound (worst plant). Bottom: the
    nominal robot's feed-forward torques [N m], their envelope over the timing's plants
    (disturbance included) and the usable ``+-(1 - reserve)`` of the torque limit.

    Parameters
    ----------
    result : PlanResult
        The plan with its timed trajectory.
    limits : TimingLimits
        The timing's limits.
    plants : PlantBatch
        The plants whose torques the timing bounds.
    robot : RobotParams
        The nominal robot (feed-forward torques).
    out : pathlib.Path
        PNG or SVG file (written atomically).
    """
    plt = _pyplot()
    traj = result.trajectory
    prof = sample_profile(traj, traj.duration_s / PROFILE_SAMPLES, PlantBatch.single(robot))
    s = np.asarray(prof["arc_length_m"])
    bounds = speed_bounds(traj.path, s, limits, plants)
    fig, (ax_v, ax_t) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    ax_v.plot(s, bounds["speed_limit_mps"], "k--", lw=1, label="speed limit")
    ax_v.plot(s, bounds["lateral_mps"], color="tab:orange", lw=1,
              label=r"lateral bound $\sqrt{a_{lat}/|\kappa|}$")
    ax_v.plot(s, bounds["wheel_speed_mps"], color="tab:purple", lw=1,
              label="wheel-speed bound")
    ax_v.plot(s, prof["speed_mps"], color="tab:blue", lw=1.8,
              label=f"optimal profile ({traj.duration_s:.2f} s)")
    top = 3.0 * max(limits.max_speed_mps, max(prof["speed_mps"]))
    ax_v.set_ylim(0.0, top)  # the bounds are infinite on straights: clipped
    ax_v.set_ylabel("speed v [m/s]")
    ax_v.set_title("Time-optimal speed profile and its bounds")
    ax_v.legend(loc="upper right", fontsize=8, ncol=2)
    tau = np.asarray(prof["wheel_torque_Nm"])
    low, high = torque_envelope(traj, _profile_times(traj.duration_s), plants)
    usable = (1.0 - limits.torque_reserve) * limits.wheel_torque_limit_Nm
    usable_label = (f"±(1 − {limits.torque_reserve:g}) × {limits.wheel_torque_limit_Nm:g} N m"
                    " usable")
    for k, (name, color) in enumerate((("right", "tab:red"), ("left", "tab:green"))):
        ax_t.fill_between(s, low[:, k], high[:, k], color=color, alpha=0.2, lw=0,
                          label=f"{name}: over {len(plants)} plant(s)")
        ax_t.plot(s, tau[:, k], color=color, lw=1.2, label=f"{name}: nominal")
    for sign in (1.0, -1.0):
        ax_t.axhline(sign * usable, color="k", ls="--", lw=1,
                     label=usable_label if sign > 0 else None)
    ax_t.set_xlabel("arc length s [m]")
    ax_t.set_ylabel("feed-forward wheel torque [N m]")
    ax_t.set_title("Feed-forward wheel torques against the usable limit")
    ax_t.set_ylim(-1.6 * usable, 1.6 * usable)
    ax_t.legend(loc="upper center", fontsize=8, ncol=3)
    fig.tight_layout()
    _save(fig, out)
