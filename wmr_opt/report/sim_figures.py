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


def _series_figure(t: np.ndarray, curves: list[tuple[np.ndarray, str | None]], ylabel: str,
                   title: str, folder: Path, name: str, fmt: str, lw: float = 0.8) -> Path:
    """One figure of time series against time [s]; a legend where curves are labelled."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for y, label in curves:
        ax.plot(t, y, lw=lw, label=label)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if any(label for _y, label in curves):
        ax.legend()
    ax.grid(True, alpha=0.3)
    return save_figure(fig, folder, name, fmt)


def _error_figure(t: np.ndarray, e1_mm: np.ndarray, e2_mm: np.ndarray, e3_deg: np.ndarray,
                  title: str, folder: Path, name: str, fmt: str) -> Path:
    """Position errors [mm] and, on a second axis, the heading error [deg]."""
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(t, e1_mm, label="e1 = x - x_r [mm]")
    ax.plot(t, e2_mm, label="e2 = y - y_r [mm]")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("position error [mm]")
    ax2 = ax.twinx()
    ax2.plot(t, e3_deg, "g--", label="e3 = phi - phi_r [deg]")
    ax2.set_ylabel("heading error [deg]")
    ax.set_title(title)
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="upper right")
    ax.grid(True, alpha=0.3)
    return save_figure(fig, folder, name, fmt)


def _path_figure(x_ref: np.ndarray, y_ref: np.ndarray, x: np.ndarray, y: np.ndarray,
                 folder: Path, fmt: str) -> Path:
    """The reference and the robot's path in the plane [m]."""
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    ax.plot(x_ref, y_ref, "k--", lw=1, label="reference")
    ax.plot(x, y, lw=1.2, label="robot")
    ax.plot(x[0], y[0], "o", label="start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("Path of the axle midpoint")
    ax.legend()
    ax.grid(True, alpha=0.3)
    return save_figure(fig, folder, "path", fmt)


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
        k = t <= t_end
        files.append(_error_figure(t[k], e1_mm[k], e2_mm[k], e3_deg[k], title, out, name, fmt))
    for name, key, label, title in (
            ("fig13_s1", "s1_mps", "s1 [m/s]", "Sliding surface s1 (speed)"),
            ("fig14_s2", "s2_radps", "s2 [rad/s]", "Sliding surface s2 (heading)"),
            ("fig15_linear_velocity", "v_mps", "v [m/s]", "Linear velocity of the axle midpoint"),
            ("fig16_angular_velocity", "w_radps", "omega [rad/s]", "Angular velocity")):
        files.append(_series_figure(t, [(ch[key], None)], label, title, out, name, fmt))
    keep6 = t <= 6.0
    files.append(_series_figure(t[keep6], [(ch["w_radps"][keep6], None)], "omega [rad/s]",
                                "Angular velocity (first 6 s)", out,
                                "fig17_angular_velocity_6s", fmt))
    right = (ch["v_mps"] + robot.half_track_m * ch["w_radps"]) / robot.wheel_radius_m
    left = (ch["v_mps"] - robot.half_track_m * ch["w_radps"]) / robot.wheel_radius_m
    for name, keep, title in (("fig18_wheel_speeds", t <= t[-1], "Wheel speeds"),
                              ("fig19_wheel_speeds_6s", keep6, "Wheel speeds (first 6 s)")):
        files.append(_series_figure(t[keep], [(right[keep], "right wheel"),
                                              (left[keep], "left wheel")],
                                    "wheel speed [rad/s]", title, out, name, fmt, lw=1.5))
    files.append(_path_figure(ref.x[0], ref.y[0], ch["x_m"], ch["y_m"], out, fmt))
    files.append(_series_figure(t, [(ch["tau1_Nm"], "tau1 (right)"),
                                    (ch["tau2_Nm"], "tau2 (left)")], "wheel torque [N m]",
                                "Wheel torques", out, "wheel_torques", fmt, lw=0.6))
    if any(np.any(np.isnan(ch[f"{name}hat_{unit}"])
                  | (ch[f"{name}hat_{unit}"] != ch[f"{name}_{unit}"]))
           for name, unit in (("x", "m"), ("y", "m"), ("v", "mps"))):
        files.append(_estimate_figure(t, ch, out, fmt))
    logger.info("wrote %d figures to %s", len(files), out)
    return files


def _estimate_figure(t: np.ndarray, ch: dict[str, np.ndarray], folder: Path, fmt: str
                     ) -> Path:
    """The law's state estimate against the truth: position [mm] and speed [mm/s] errors."""
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    ax1.plot(t, 1e3 * (ch["xhat_m"] - ch["x_m"]), lw=0.7, label="x estimate - x [mm]")
    ax1.plot(t, 1e3 * (ch["yhat_m"] - ch["y_m"]), lw=0.7, label="y estimate - y [mm]")
    ax1.set_ylabel("position [mm]")
    ax1.set_title("State the law sees: estimate - truth (none before the first frame)",
                  fontsize=10)
    ax1.legend(loc="upper right")
    ax1.grid(True, alpha=0.3)
    ax2.plot(t, 1e3 * (ch["vhat_mps"] - ch["v_mps"]), lw=0.7, color="C2")
    ax2.set_ylabel("speed [mm/s]")
    ax2.set_xlabel("time [s]")
    ax2.grid(True, alpha=0.3)
    return save_figure(fig, folder, "estimate_errors", fmt)
