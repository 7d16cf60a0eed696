"""Figures of a single closed-loop run, in the manner of the paper's Figs. 11-19.

Every figure has a title and axis labels with units; PNG by default (SVG on request).
"""

from __future__ import annotations

import logging
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from wmr_opt.model.angles import wrap_angle  # noqa: E402
from wmr_opt.model.params import RobotParams  # noqa: E402
from wmr_opt.report.figures import save_figure  # noqa: E402
from wmr_opt.sim.batch import Trace  # noqa: E402

logger = logging.getLogger(__name__)


def plot_run(trace: Trace, robot: RobotParams, folder: str | Path, sample: int = 0,
             fmt: str = "png") -> list[Path]:
    """Draw the run's figures into ``folder``; returns the files written.

    Parameters
    ----------
    trace : Trace
        Recorded time histories.
    robot : RobotParams
        The simulated plant (for the wheel speeds).
    folder : path
        Output folder (created).
    sample : int
        Which sample of the batch to draw.
    fmt : {"png", "svg"}
        File format.
    """
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    t = trace.t_s
    ch = {k: v[:, sample] for k, v in trace.channels.items()}
    ref = trace.reference
    e1_mm = 1e3 * (ch["x_m"] - ref.x[0])
    e2_mm = 1e3 * (ch["y_m"] - ref.y[0])
    e3_deg = np.degrees(wrap_angle(ch["phi_rad"] - ref.phi[0]))
    files = []

    for name, t_end, title in (("fig11_tracking_errors", t[-1], "Tracking errors (full time)"),
                               ("fig12_tracking_errors_4s", min(4.0, t[-1]),
                                "Tracking errors (first 4 s)")):
        keep = t <= t_end
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.plot(t[keep], e1_mm[keep], label="e1 = x - x_r [mm]")
        ax.plot(t[keep], e2_mm[keep], label="e2 = y - y_r [mm]")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("position error [mm]")
        ax2 = ax.twinx()
        ax2.plot(t[keep], e3_deg[keep], "g--", label="e3 = phi - phi_r [deg]")
        ax2.set_ylabel("heading error [deg]")
        ax.set_title(title)
        lines = ax.get_legend_handles_labels()
        lines2 = ax2.get_legend_handles_labels()
        ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="upper right")
        ax.grid(True, alpha=0.3)
        files.append(save_figure(fig, out, name, fmt))

    for name, key, label, title in (
            ("fig13_s1", "s1_mps", "s1 [m/s]", "Sliding surface s1 (speed)"),
            ("fig14_s2", "s2_radps", "s2 [rad/s]", "Sliding surface s2 (heading)"),
            ("fig15_linear_velocity", "v_mps", "v [m/s]", "Linear velocity of the axle midpoint"),
            ("fig16_angular_velocity", "w_radps", "omega [rad/s]", "Angular velocity")):
        fig, ax = plt.subplots(figsize=(7, 3.5))
        ax.plot(t, ch[key], lw=0.8)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(label)
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
        files.append(save_figure(fig, out, name, fmt))

    keep6 = t <= 6.0
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(t[keep6], ch["w_radps"][keep6], lw=0.8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("omega [rad/s]")
    ax.set_title("Angular velocity (first 6 s)")
    ax.grid(True, alpha=0.3)
    files.append(save_figure(fig, out, "fig17_angular_velocity_6s", fmt))

    right = (ch["v_mps"] + robot.half_track_m * ch["w_radps"]) / robot.wheel_radius_m
    left = (ch["v_mps"] - robot.half_track_m * ch["w_radps"]) / robot.wheel_radius_m
    for name, keep, title in (("fig18_wheel_speeds", t <= t[-1], "Wheel speeds"),
                              ("fig19_wheel_speeds_6s", keep6, "Wheel speeds (first 6 s)")):
        fig, ax = plt.subplots(figsize=(7, 3.5))
        ax.plot(t[keep], right[keep], label="right wheel")
        ax.plot(t[keep], left[keep], label="left wheel")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("wheel speed [rad/s]")
        ax.set_title(title)
        ax.legend()
        ax.grid(True, alpha=0.3)
        files.append(save_figure(fig, out, name, fmt))

    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    ax.plot(ref.x[0], ref.y[0], "k--", lw=1, label="reference")
    ax.plot(ch["x_m"], ch["y_m"], lw=1.2, label="robot")
    ax.plot(ch["x_m"][0], ch["y_m"][0], "o", label="start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("Path of the axle midpoint")
    ax.legend()
    ax.grid(True, alpha=0.3)
    files.append(save_figure(fig, out, "path", fmt))

    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(t, ch["tau1_Nm"], lw=0.6, label="tau1 (right)")
    ax.plot(t, ch["tau2_Nm"], lw=0.6, label="tau2 (left)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("wheel torque [N m]")
    ax.set_title("Wheel torques")
    ax.legend()
    ax.grid(True, alpha=0.3)
    files.append(save_figure(fig, out, "wheel_torques", fmt))
    logger.info("wrote %d figures to %s", len(files), out)
    return files
