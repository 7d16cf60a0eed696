"""The tuning objective where vertices never settled (inf): inf, never NaN."""

from __future__ import annotations

import math

import numpy as np

from wmr_opt.sim.metrics import CHATTER_METRIC
from wmr_opt.study.tune import objective_value


def _params(quantile: float) -> dict:
    return {"objective": "t_settle_1mm_s", "quantile": quantile, "max_peak_torque_Nm": 20.0,
            "max_torque_variation_Nm_per_s": 0.0}


def test_a_quantile_among_unsettled_vertices_is_inf_not_nan():
    metrics = {"t_settle_1mm_s": [1.0, math.nan, math.nan, 2.0],
               "peak_wheel_torque_Nm": [5.0] * 4, CHATTER_METRIC: [1.0] * 4,
               "diverged": [False] * 4}
    worst = objective_value(metrics, _params(1.0))
    assert worst["objective"] == math.inf and not worst["feasible"]
    assert np.isfinite(worst["penalised"]) or worst["penalised"] == math.inf
    assert not math.isnan(worst["penalised"])
    median = objective_value(metrics, _params(0.25))
    assert median["objective"] == 1.75  # linear interpolation between finite values kept
