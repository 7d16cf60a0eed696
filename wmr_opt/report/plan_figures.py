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
from wmr_opt.planning.topp_model import (
    path_geometry,
    path_speed_accel,
    wheel_speed_factor,
    wheel_torques,
)
from wmr_opt.trajectory import PathTrajectory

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


def profile_curves(trajectory: PathTrajectory, plants: PlantBatch, robot: RobotParams,
                   limits: TimingLimits, samples: int = PROFILE_SAMPLES
                   ) -> dict[str, np.ndarray]:
    """The timed path's speed, accelerations, wheel speeds and torques, and their bounds.

    Parameters
    ----------
    trajectory : PathTrajectory
        The timed path.
    plants : PlantBatch
        The plants whose wheel speeds and torques the timing bounds (envelopes over them).
    robot : RobotParams
        The nominal robot (the nominal curves).
    limits : TimingLimits
        The timing's limits (the pointwise speed bounds).
    samples : int
        Samples over the duration (the end is sampled too).

    Returns
    -------
    dict of numpy.ndarray
        ``t_s`` [s], ``s_m`` [m], ``speed_mps``, ``accel_mps2`` (tangential),
        ``lateral_mps2`` (``v w``), the bounds ``speed_limit_mps``, ``lateral_mps`` and
        ``wheel_speed_mps`` [m/s] (:func:`~wmr_opt.planning.timing.speed_bounds`),
        ``wheel_speed_radps`` (nominal, ``(n, 2)`` right/left), ``wheel_speed_worst_radps``
        (largest over the plants and wheels, ``(n,)``), ``torque_Nm`` (nominal
        feed-forward, ``(n, 2)``), ``torque_low_Nm`` and ``torque_high_Nm`` (envelope over
        the plants, disturbance included, ``(n, 2)``) [N m].
    """
    t = np.append(np.arange(0.0, trajectory.duration_s, trajectory.duration_s / samples),
                  trajectory.duration_s)
    s = trajectory.profile.evaluate(t)
    geom = path_geometry(trajectory.path, s[0])
    speed, accel = path_speed_accel(geom, s[2], s[1] ** 2)
    r, b = robot.wheel_radius_m, robot.half_track_m
    wheel = np.stack([(geom.sigma + b * geom.kappa) * s[1] / r,
                      (geom.sigma - b * geom.kappa) * s[1] / r], axis=1)
    nominal = PlantBatch.single(robot)
    low, high = torque_envelope(trajectory, t, plants)
    return {"t_s": t, "s_m": s[0], "speed_mps": speed, "accel_mps2": accel,
            "lateral_mps2": geom.sigma * geom.kappa * s[1] ** 2,
            **speed_bounds(trajectory.path, s[0], limits, plants),
            "wheel_speed_radps": wheel,
            "wheel_speed_worst_radps": wheel_speed_factor(geom, plants) * s[1],
            "torque_Nm": wheel_torques(geom, s[2], s[1] ** 2, nominal)[0],
            "torque_low_Nm": low, "torque_high_Nm": high}


def _limit_lines(ax: Any, value: float, label: str, color: str = "k") -> None:
    """Dashed lines at ``+-value`` (one legend entry)."""
    for sign in (1.0, -1.0):
        ax.axhline(sign * value, color=color, ls="--", lw=1, label=label if sign > 0 else None)


def plot_timing_limits(curves: dict[str, np.ndarray], limits: TimingLimits, plant_count: int,
                       out: Path) -> None:
    """Speed, accelerations, wheel speeds and wheel torques against time, with their limits.

    Four panels over time [s]: the speed [m/s] with the speed limit and the pointwise
    lateral and wheel-speed bounds; the tangential and lateral accelerations [m/s^2]
    against ``+-max_accel_mps2`` and ``+-max_lateral_accel_mps2``; the nominal wheel speeds
    [rad/s] and the largest over the plants against ``+-wheel_speed_limit_radps``; the
    nominal feed-forward torques [N m] with their envelope over the plants against the
    limit and its usable part.

    Parameters
    ----------
    curves : dict
        :func:`profile_curves`.
    limits : TimingLimits
        The timing's limits.
    plant_count : int
        Number of plants of the envelopes (for the legend).
    out : pathlib.Path
        PNG or SVG file (written atomically).
    """
    plt = _pyplot()
    t = curves["t_s"]
    fig, (ax_v, ax_a, ax_w, ax_t) = plt.subplots(4, 1, figsize=(9, 11), sharex=True)
    ax_v.plot(t, curves["speed_limit_mps"], "k--", lw=1, label="speed limit")
    ax_v.plot(t, curves["lateral_mps"], color="tab:orange", lw=1, label="lateral bound")
    ax_v.plot(t, curves["wheel_speed_mps"], color="tab:purple", lw=1,
              label="wheel-speed bound")
    ax_v.plot(t, curves["speed_mps"], color="tab:blue", lw=1.8, label="speed v")
    ax_v.set_ylim(0.0, 2.0 * max(limits.max_speed_mps, float(np.max(curves["speed_mps"]))))
    ax_v.set_ylabel("speed [m/s]")
    ax_v.set_title(f"Time-optimal profile ({t[-1]:.2f} s) against its limits")
    ax_a.plot(t, curves["accel_mps2"], color="tab:blue", lw=1.2, label="tangential dv/dt")
    ax_a.plot(t, curves["lateral_mps2"], color="tab:orange", lw=1.2, label="lateral v w")
    _limit_lines(ax_a, limits.max_accel_mps2, "± tangential limit")
    _limit_lines(ax_a, limits.max_lateral_accel_mps2, "± lateral limit", "tab:orange")
    ax_a.set_ylabel("acceleration [m/s²]")
    ax_a.set_title("Accelerations")
    ws = curves["wheel_speed_radps"]
    ax_w.plot(t, ws[:, 0], color="tab:red", lw=1.2, label="right (nominal)")
    ax_w.plot(t, ws[:, 1], color="tab:green", lw=1.2, label="left (nominal)")
    ax_w.plot(t, curves["wheel_speed_worst_radps"], color="0.4", lw=0.8,
              label=f"largest over {plant_count} plant(s)")
    _limit_lines(ax_w, limits.wheel_speed_limit_radps, "± wheel-speed limit")
    ax_w.set_ylabel("wheel speed [rad/s]")
    ax_w.set_title("Wheel speeds")
    for k, (name, color) in enumerate((("right", "tab:red"), ("left", "tab:green"))):
        ax_t.fill_between(t, curves["torque_low_Nm"][:, k], curves["torque_high_Nm"][:, k],
                          color=color, alpha=0.2, lw=0, label=f"{name}: {plant_count} plants")
        ax_t.plot(t, curves["torque_Nm"][:, k], color=color, lw=1.2, label=f"{name}: nominal")
    _limit_lines(ax_t, limits.wheel_torque_limit_Nm, "± torque limit")
    _limit_lines(ax_t, (1.0 - limits.torque_reserve) * limits.wheel_torque_limit_Nm,
                 f"± usable ({1.0 - limits.torque_reserve:g} of the limit)", "0.5")
    ax_t.set_ylabel("feed-forward torque [N m]")
    ax_t.set_title("Feed-forward wheel torques")
    ax_t.set_xlabel("time [s]")
    for ax in (ax_v, ax_a, ax_w, ax_t):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=7, ncol=3)
    fig.tight_layout()
    _save(fig, out)


def plot_rest_to_rest(result: PlanResult, run: dict[str, np.ndarray], torque_limit_Nm: float,
                      out: Path) -> None:
    """A tracking run of the plan: the path on the map, the error and the torques over time.

    Parameters
    ----------
    result : PlanResult
        The plan (the map and its trajectory).
    run : dict
        ``t_s`` [s], ``x_m``, ``y_m``, ``ref_x_m``, ``ref_y_m`` [m], ``error_m`` [m],
        ``tau1_Nm``, ``tau2_Nm`` [N m], ``v_mps``, ``ref_v_mps`` [m/s].
    torque_limit_Nm : float
        The controller's wheel-torque limit [N m] (0: none).
    out : pathlib.Path
        PNG or SVG file (written atomically).
    """
    plt = _pyplot()
    fig = plt.figure(figsize=(12, 7))
    grid = fig.add_gridspec(3, 2, width_ratios=(1.2, 1.0))
    ax_map = fig.add_subplot(grid[:, 0])
    draw_map(ax_map, result, graph=False)
    ax_map.plot(run["ref_x_m"], run["ref_y_m"], "-", color="tab:green", lw=2.5, alpha=0.6,
                label="reference")
    ax_map.plot(run["x_m"], run["y_m"], "--", color="tab:blue", lw=1, label="robot")
    ax_map.set_title("Rest to rest on the planned path")
    ax_map.legend(loc="best", fontsize=8)
    t = run["t_s"]
    ax_e, ax_v, ax_t = (fig.add_subplot(grid[k, 1]) for k in range(3))
    ax_e.plot(t, 1e3 * run["error_m"], color="tab:blue", lw=0.8)
    ax_e.set_ylabel("position error [mm]")
    ax_e.set_title("Position error")
    ax_v.plot(t, run["ref_v_mps"], color="tab:green", lw=2, alpha=0.6, label="reference")
    ax_v.plot(t, run["v_mps"], color="tab:blue", lw=0.8, label="robot")
    ax_v.set_ylabel("speed [m/s]")
    ax_v.set_title("Linear velocity")
    ax_v.legend(loc="upper right", fontsize=7)
    ax_t.plot(t, run["tau1_Nm"], color="tab:red", lw=0.6, label="right")
    ax_t.plot(t, run["tau2_Nm"], color="tab:green", lw=0.6, label="left")
    if torque_limit_Nm > 0:
        _limit_lines(ax_t, torque_limit_Nm, f"± {torque_limit_Nm:g} N m")
    ax_t.set_ylabel("wheel torque [N m]")
    ax_t.set_xlabel("time [s]")
    ax_t.set_title("Wheel torques")
    ax_t.legend(loc="upper right", fontsize=7, ncol=3)
    for ax in (ax_e, ax_v, ax_t):
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    _save(fig, out)
