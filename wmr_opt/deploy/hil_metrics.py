"""The metrics of ``wmr-opt simulate`` for one recorded closed loop (a HIL run).

The series is fed, period by period, through the accumulator update generated from the
simulator's one declaration (:func:`wmr_opt.sim.kernel.numpy_accumulator_update`), and
the accumulators are turned into metrics by :func:`wmr_opt.sim.metrics.finalize`: the
same definitions as a simulation, written nowhere else.
"""

from __future__ import annotations

import math

import numpy as np

from wmr_opt.sim.accumulators import SIGNAL_NAMES, updated
from wmr_opt.sim.kernel import (
    ACC_NAMES,
    ACCUMULATORS,
    initial_accumulators,
    numpy_accumulator_update,
)
from wmr_opt.sim.metrics import finalize


def series_metrics(series: dict[str, np.ndarray], control_period_s: float,
                   rms_after_s: float, diverged_at_s: float = math.inf
                   ) -> dict[str, np.ndarray]:
    """Metrics of one run from its per-period series.

    Parameters
    ----------
    series : dict of numpy.ndarray
        ``t_s``, ``error_m``, ``tau1_Nm``, ``tau2_Nm``, ``s1``, ``s2``, ``p_norm_mps``,
        ``saturated`` (0/1) and optionally ``arrived`` (0/1, the law's arrival flag), one
        value per control period, up to the end or the divergence.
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
    update = numpy_accumulator_update()
    acc = dict(zip(ACC_NAMES, initial_accumulators(1), strict=True))
    rows = [ACC_NAMES[j] for j in updated(ACCUMULATORS)]
    columns = ("t_s", "error_m", "tau1_Nm", "tau2_Nm", "s1", "s2", "p_norm_mps", "saturated")
    values = np.column_stack([np.asarray(series[c], dtype=float) for c in columns])
    one = np.ones(1)
    for t, err, tau1, tau2, s1, s2, pn, sat in values:
        after = one if t >= rms_after_s - 1e-12 else np.zeros(1)
        sig = dict(t=t, err=err * one, tau1=tau1 * one, tau2=tau2 * one, s1=s1 * one,
                   s2=s2 * one, pn=pn * one, sat=sat * one, live=one, after=after,
                   # the HIL law sees the plant's state: no estimate error, no frames
                   est_pos2=0.0 * one, est_head2=0.0 * one, est_speed2=0.0 * one,
                   est_after=after, dropped=0.0 * one)
        with np.errstate(all="ignore"):
            new = update(list(acc.values()), [sig[name] for name in SIGNAL_NAMES])
        acc.update(zip(rows, new, strict=True))
    # set by the kernel from the law's arrival flag, not by the declared updates
    arrived = np.asarray(series.get("arrived", np.zeros(values.shape[0])), dtype=float)
    outside = values[arrived < 0.5, 0]
    acc["last_not_arrived_s"] = np.array([outside.max() if outside.size else -1.0])
    acc["arrived_last"] = np.array([arrived[-1] if arrived.size else 0.0])
    acc["alive"] = np.array([0.0 if math.isfinite(diverged_at_s) else 1.0])
    acc["diverged_at_s"] = np.array([diverged_at_s])
    column = np.stack([np.broadcast_to(np.asarray(acc[name], float), (1,))
                       for name in ACC_NAMES])
    return finalize(column, control_period_s)
