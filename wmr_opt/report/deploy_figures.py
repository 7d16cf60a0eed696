"""The deployment check's figure: the HIL run against the same run in the simulator."""

from __future__ import annotations

import logging
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from wmr_opt.report.figures import save_figure  # noqa: E402

logger = logging.getLogger(__name__)


def plot_hil_vs_sim(series: dict[str, np.ndarray], tolerance_mm: float, folder: Path,
                    name: str = "hil_vs_sim") -> Path:
    """Position error over time in both runs, their difference and the wheel torques.

    Parameters
    ----------
    series : dict of numpy.ndarray
        ``t_s`` [s]; ``hil_error_m``, ``sim_error_m`` (distance to the reference [m]);
        ``position_difference_m`` (HIL pose to simulated pose [m]); ``hil_tau1_Nm``,
        ``hil_tau2_Nm``, ``sim_tau1_Nm``, ``sim_tau2_Nm`` [N m]. The middle panel shows
        the pose difference and the signed difference of the two errors.
    tolerance_mm : float
        The check's tolerance on the position difference, drawn as a line [mm].
    folder : pathlib.Path
        Existing output folder.
    name : str
        File name without the extension.

    Returns
    -------
    pathlib.Path
        The PNG file.
    """
    t = series["t_s"]
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 8), sharex=True)
    ax = axes[0]
    ax.plot(t, 1e3 * series["sim_error_m"], lw=1.6, label="simulation (ideal loop)")
    ax.plot(t, 1e3 * series["hil_error_m"], "--", lw=1.0, label="HIL (emulated board)")
    ax.set_ylabel("position error [mm]")
    ax.set_title("Distance to the reference: HIL vs simulation")
    ax.legend()
    ax = axes[1]
    ax.plot(t, 1e3 * series["position_difference_m"], color="C3", lw=1.0,
            label="|p_HIL - p_sim| (pose)")
    ax.plot(t, 1e3 * (series["hil_error_m"] - series["sim_error_m"]), color="C4", lw=0.8,
            label="error_HIL - error_sim")
    ax.axhline(tolerance_mm, color="k", ls=":", lw=1.0,
               label=f"tolerance {tolerance_mm:g} mm")
    ax.set_ylabel("position difference [mm]")
    ax.set_title("Difference of the two runs: pose (encoders vs simulated) and error")
    ax.legend()
    ax = axes[2]
    for wheel, color in (("1", "C0"), ("2", "C1")):
        ax.plot(t, series[f"sim_tau{wheel}_Nm"], color=color, lw=1.6,
                label=f"simulation, wheel {wheel}")
        ax.plot(t, series[f"hil_tau{wheel}_Nm"], "--", color="k" if wheel == "1" else "C2",
                lw=0.8, label=f"HIL, wheel {wheel}")
    ax.set_ylabel("wheel torque [N m]")
    ax.set_xlabel("time [s]")
    ax.set_title("Wheel torques commanded")
    ax.legend(ncol=2, fontsize="small")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return save_figure(fig, folder, name)
