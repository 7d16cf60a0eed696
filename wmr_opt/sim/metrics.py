"""Per-sample metrics of a batch simulation, from the kernel's accumulators.

All metrics are arrays of shape ``(N,)``; units are in the names.
"""

from __future__ import annotations

import numpy as np

from wmr_opt.sim.kernel import ACC_NAMES

#: The metrics every batch run returns, in report order.
METRIC_NAMES = (
    "t_settle_1mm_s", "t_settle_1cm_s", "rms_error_m", "max_error_m",
    "peak_wheel_torque_Nm", "rms_wheel_torque_Nm", "saturation_fraction",
    "s1_switches_per_s", "s2_switches_per_s", "torque_variation_Nm_per_s",
    "min_p_norm_mps", "diverged", "diverged_at_s", "final_error_m",
)

METRIC_DESCRIPTIONS = {
    "t_settle_1mm_s": "time after which the position error stays below 1 mm [s] (inf if never)",
    "t_settle_1cm_s": "time after which the position error stays below 1 cm [s] (inf if never)",
    "rms_error_m": "RMS position error after rms_after_s [m]",
    "max_error_m": "maximum position error after rms_after_s [m]",
    "peak_wheel_torque_Nm": "largest |wheel torque| applied [N m]",
    "rms_wheel_torque_Nm": "RMS wheel torque over both wheels [N m]",
    "saturation_fraction": "fraction of control periods with a wheel torque at its limit",
    "s1_switches_per_s": "sign changes of the speed surface s1 per second [1/s]",
    "s2_switches_per_s": "sign changes of the heading surface s2 per second [1/s]",
    "torque_variation_Nm_per_s": "total variation of the wheel torques per second [N m/s]",
    "min_p_norm_mps": "smallest |p| (commanded speed) seen [m/s]",
    "diverged": "non-finite state or error above the bound: the sample was stopped",
    "diverged_at_s": "time of divergence [s] (inf if it did not diverge)",
    "final_error_m": "position error at the last control instant [m]",
}

#: Metrics for which larger is better: their criteria are lower bounds.
LOWER_BOUND_METRICS = ("min_p_norm_mps",)
#: Metric used as "chattering" in Pareto fronts and tuning limits.
CHATTER_METRIC = "torque_variation_Nm_per_s"
#: Metrics that can carry a pass/fail criterion (all numeric metrics).
CRITERIA_METRICS = tuple(m for m in METRIC_NAMES if m not in ("diverged", "diverged_at_s"))


def finalize(acc: np.ndarray, control_period_s: float) -> dict[str, np.ndarray]:
    """Turn the kernel's accumulators (shape ``(len(ACC_NAMES), N)``) into metrics."""
    a = {name: acc[j] for j, name in enumerate(ACC_NAMES)}
    dt = control_period_s
    diverged = a["alive"] < 0.5
    with np.errstate(divide="ignore", invalid="ignore"):
        def settle(last_above: np.ndarray, threshold: float) -> np.ndarray:
            t = np.where(last_above < 0, 0.0, last_above + dt)
            return np.where(diverged | (a["last_err_m"] > threshold), np.inf, t)

        live_time = a["count_all"] * dt
        rms = np.sqrt(a["sum_sq_err_after"] / a["count_after"])
        metrics = {
            "t_settle_1mm_s": settle(a["last_above_1mm_s"], 1e-3),
            "t_settle_1cm_s": settle(a["last_above_1cm_s"], 1e-2),
            "rms_error_m": np.where(diverged, np.inf, rms),
            "max_error_m": np.where(diverged, np.inf, a["max_err_after_m"]),
            "peak_wheel_torque_Nm": a["peak_torque_Nm"].copy(),
            "rms_wheel_torque_Nm": np.sqrt(a["sum_sq_torque"] / a["count_all"]),
            "saturation_fraction": a["saturated_count"] / a["count_all"],
            "s1_switches_per_s": a["s1_switches"] / live_time,
            "s2_switches_per_s": a["s2_switches"] / live_time,
            "torque_variation_Nm_per_s": a["torque_variation_Nm"] / live_time,
            "min_p_norm_mps": a["min_p_mps"].copy(),
            "diverged": diverged,
            "diverged_at_s": a["diverged_at_s"].copy(),
            "final_error_m": np.where(diverged, np.inf, a["last_err_m"]),
        }
    return metrics
