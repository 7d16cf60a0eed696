"""The metrics of ``wmr-opt simulate`` for one recorded closed loop (a HIL run).

The accumulators of :data:`wmr_opt.sim.kernel.ACC_NAMES` are computed from the time series
after the run, with the same definitions as the simulation kernel, and turned into metrics
by :func:`wmr_opt.sim.metrics.finalize`.
"""

from __future__ import annotations

import math

import numpy as np

from wmr_opt.sim.kernel import ACC_NAMES, initial_accumulators
from wmr_opt.sim.metrics import finalize


def _switches(s: np.ndarray) -> float:
    sign = np.sign(s)
    nonzero = sign[sign != 0]
    return float(np.count_nonzero(nonzero[1:] * nonzero[:-1] < 0))


def series_metrics(series: dict[str, np.ndarray], control_period_s: float,
                   rms_after_s: float, diverged_at_s: float = math.inf
                   ) -> dict[str, np.ndarray]:
    """Metrics of one run from its per-period series.

    Parameters
    ----------
    series : dict of numpy.ndarray
        ``t_s``, ``error_m``, ``tau1_Nm``, ``tau2_Nm``, ``s1``, ``s2``, ``p_norm_mps`` and
        ``saturated`` (0/1), one value per control period, up to the end or the divergence.
    control_period_s : float
        Control period [s].
    rms_after_s : float
        Start of the RMS window [s].
    diverged_at_s : float
        Time the run was stopped for divergence [s] (inf when it was not).

    Returns
    -------
    dict of numpy.ndarray
        :data:`wmr_opt.sim.metrics.METRIC_NAMES`, each of shape ``(1,)``.
    """
    t, err = series["t_s"], series["error_m"]
    tau1, tau2 = series["tau1_Nm"], series["tau2_Nm"]
    after = t >= rms_after_s - 1e-12
    acc = {name: value[0] for name, value in zip(ACC_NAMES, initial_accumulators(1),
                                                  strict=True)}
    above_mm, above_cm = t[err > 1e-3], t[err > 1e-2]
    acc.update(
        last_above_1mm_s=above_mm.max() if above_mm.size else -1.0,
        last_above_1cm_s=above_cm.max() if above_cm.size else -1.0,
        sum_sq_err_after=float(np.sum(err[after] ** 2)), count_after=float(after.sum()),
        max_err_after_m=float(err[after].max()) if after.any() else 0.0,
        peak_torque_Nm=float(np.max(np.maximum(np.abs(tau1), np.abs(tau2)), initial=0.0)),
        sum_sq_torque=float(np.sum(0.5 * (tau1**2 + tau2**2))), count_all=float(t.size),
        saturated_count=float(np.sum(series["saturated"])),
        s1_switches=_switches(series["s1"]), s2_switches=_switches(series["s2"]),
        torque_variation_Nm=float(np.sum(np.abs(np.diff(tau1)) + np.abs(np.diff(tau2)))),
        min_p_mps=float(np.min(series["p_norm_mps"], initial=math.inf)),
        alive=0.0 if math.isfinite(diverged_at_s) else 1.0, diverged_at_s=diverged_at_s,
        last_err_m=float(err[-1]) if err.size else math.inf,
    )
    column = np.array([[acc[name]] for name in ACC_NAMES])
    return finalize(column, control_period_s)
