"""Per-sample metrics of a batch simulation, declared once, from the kernel's accumulators.

Each :class:`Metric` has its name (units in the name), unit, description, direction
(whether larger is better), whether a study may use it as a criterion, and its
finalisation from the accumulators of :mod:`wmr_opt.sim.accumulators`. The name tuples
the rest of the package uses (:data:`METRIC_NAMES`, :data:`CRITERIA_METRICS`,
:data:`LOWER_BOUND_METRICS`...) are derived from :data:`METRICS`, so a new metric is one
entry here (plus an accumulator entry if it needs a new running value).

All metrics are arrays of shape ``(N,)``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from wmr_opt.sim.accumulators import ACCUMULATORS, accumulator_names

Accs = Mapping[str, np.ndarray]


@dataclass(frozen=True)
class Metric:
    """One per-sample metric.

    Attributes
    ----------
    name : str
        Key in :attr:`wmr_opt.sim.batch.BatchResult.metrics` (units in the name).
    unit : str
        Unit ("1" for a ratio or count rate without one, "" for a flag).
    description : str
        What it measures, with the unit in brackets.
    larger_is_better : bool
        Direction: True when a larger value is better (a study bounds it from below and
        its worst case is its minimum).
    criterion : bool
        Whether a study may use it as an objective or constraint.
    compute : callable
        ``compute(acc, control_period_s) -> numpy.ndarray``: the metric from the
        accumulators (name -> array of shape ``(N,)``) and the control period [s].
    """

    name: str
    unit: str
    description: str
    larger_is_better: bool
    criterion: bool
    compute: Callable[[Accs, float], np.ndarray]


def _diverged(a: Accs) -> np.ndarray:
    return a["alive"] < 0.5


def _settle(last_above: str, threshold_m: float) -> Callable[[Accs, float], np.ndarray]:
    def compute(a: Accs, dt: float) -> np.ndarray:
        t = np.where(a[last_above] < 0, 0.0, a[last_above] + dt)
        return np.where(_diverged(a) | (a["last_err_m"] > threshold_m), np.inf, t)

    return compute


def _unless_diverged(value: Callable[[Accs], np.ndarray]) -> Callable[[Accs, float], np.ndarray]:
    return lambda a, dt: np.where(_diverged(a), np.inf, value(a))


def _per_live_second(count: str) -> Callable[[Accs, float], np.ndarray]:
    def rate(a: Accs, dt: float) -> np.ndarray:
        with np.errstate(over="ignore", divide="ignore"):  # inf is the honest rate there
            return a[count] / (a["count_all"] * dt)

    return rate


def _arrived_at(a: Accs, dt: float) -> np.ndarray:
    t = np.where(a["last_not_arrived_s"] < 0, 0.0, a["last_not_arrived_s"] + dt)
    return np.where(_diverged(a) | (a["arrived_last"] < 0.5), np.inf, t)


def _estimate_rms(total: str) -> Callable[[Accs, float], np.ndarray]:
    def compute(a: Accs, dt: float) -> np.ndarray:
        rms = np.sqrt(a[total] / a["count_est_after"])
        return np.where(a["count_est_after"] > 0, rms, np.inf)

    return compute


def _copy(name: str) -> Callable[[Accs, float], np.ndarray]:
    return lambda a, dt: a[name].copy()


#: The metrics every batch run returns, in report order.
METRICS: tuple[Metric, ...] = (
    Metric("t_settle_1mm_s", "s",
           "time after which the position error stays below 1 mm [s] (inf if never)",
           False, True, _settle("last_above_1mm_s", 1e-3)),
    Metric("t_settle_1cm_s", "s",
           "time after which the position error stays below 1 cm [s] (inf if never)",
           False, True, _settle("last_above_1cm_s", 1e-2)),
    Metric("rms_error_m", "m", "RMS position error after rms_after_s [m]", False, True,
           _unless_diverged(lambda a: np.sqrt(a["sum_sq_err_after"] / a["count_after"]))),
    Metric("max_error_m", "m", "maximum position error after rms_after_s [m]", False, True,
           _unless_diverged(lambda a: a["max_err_after_m"])),
    Metric("peak_wheel_torque_Nm", "N m", "largest |wheel torque| applied [N m]", False, True,
           _copy("peak_torque_Nm")),
    Metric("rms_wheel_torque_Nm", "N m", "RMS wheel torque over both wheels [N m]", False,
           True, lambda a, dt: np.sqrt(a["sum_sq_torque"] / a["count_all"])),
    Metric("saturation_fraction", "1",
           "fraction of control periods with a wheel torque at its limit", False, True,
           lambda a, dt: a["saturated_count"] / a["count_all"]),
    Metric("s1_switches_per_s", "1/s", "sign changes of the speed surface s1 per second [1/s]",
           False, True, _per_live_second("s1_switches")),
    Metric("s2_switches_per_s", "1/s",
           "sign changes of the heading surface s2 per second [1/s]", False, True,
           _per_live_second("s2_switches")),
    Metric("torque_variation_Nm_per_s", "N m/s",
           "total variation of the wheel torques per second [N m/s]", False, True,
           _per_live_second("torque_variation_Nm")),
    Metric("min_p_norm_mps", "m/s", "smallest |p| (commanded speed) seen [m/s]", True, True,
           _copy("min_p_mps")),
    Metric("diverged", "", "non-finite state or error above the bound: the sample was stopped",
           False, False, lambda a, dt: _diverged(a)),
    Metric("diverged_at_s", "s", "time of divergence [s] (inf if it did not diverge)", True,
           False, _copy("diverged_at_s")),
    Metric("arrived_at_s", "s",
           "time from which the robot stays arrived: reference stopped, pose held within "
           "the arrival tolerances [s] (inf if never)", False, True, _arrived_at),
    Metric("final_error_m", "m", "position error at the last control instant [m]", False,
           True, _unless_diverged(lambda a: a["last_err_m"])),
    Metric("estimate_position_rms_m", "m",
           "RMS position error of the law's state estimate after rms_after_s [m] (0 in the "
           "ideal loop; inf if no frame arrived)", False, True,
           _estimate_rms("sum_sq_est_pos")),
    Metric("estimate_heading_rms_rad", "rad",
           "RMS heading error of the estimate after rms_after_s [rad]", False, True,
           _estimate_rms("sum_sq_est_head")),
    Metric("estimate_speed_rms_mps", "m/s",
           "RMS forward-speed error of the estimate after rms_after_s [m/s]", False, True,
           _estimate_rms("sum_sq_est_speed")),
    Metric("frames_dropped", "", "camera frames lost while the sample ran", False, False,
           _copy("frames_dropped")),
)

#: Metric names, in report order.
METRIC_NAMES = tuple(m.name for m in METRICS)
#: Metric name -> description (with its unit).
METRIC_DESCRIPTIONS = {m.name: m.description for m in METRICS}
#: Metrics a study may use as objective or constraint (all but the divergence flags).
CRITERIA_METRICS = tuple(m.name for m in METRICS if m.criterion)
#: Criteria where larger is better: a study bounds them from below; their worst is the min.
LOWER_BOUND_METRICS = tuple(m.name for m in METRICS if m.criterion and m.larger_is_better)
#: The chattering measure (the third axis of a study's Pareto front).
CHATTER_METRIC = "torque_variation_Nm_per_s"


def finalize(acc: np.ndarray, control_period_s: float) -> dict[str, np.ndarray]:
    """The metrics from the kernel's accumulators.

    Parameters
    ----------
    acc : numpy.ndarray
        Shape ``(len(ACCUMULATORS), N)``, rows in the order of
        :data:`wmr_opt.sim.accumulators.ACCUMULATORS`.
    control_period_s : float
        Control period of the run [s].

    Returns
    -------
    dict of str to numpy.ndarray
        :data:`METRIC_NAMES` -> arrays of shape ``(N,)`` (``diverged`` is boolean).
    """
    names = accumulator_names(ACCUMULATORS)
    if acc.shape[0] != len(names):
        raise ValueError(f"acc: expected {len(names)} accumulator rows, got {acc.shape[0]}")
    a = dict(zip(names, acc, strict=True))
    with np.errstate(divide="ignore", invalid="ignore"):
        return {m.name: m.compute(a, control_period_s) for m in METRICS}
