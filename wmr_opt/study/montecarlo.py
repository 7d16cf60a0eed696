"""Monte Carlo analysis: failure probability with a Clopper-Pearson bound, quantiles."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.stats import beta

from wmr_opt.sim.metrics import LOWER_BOUND_METRICS, METRIC_NAMES
from wmr_opt.study.evaluate import sample_failures, worst

QUANTILES = (0.5, 0.9, 0.95, 0.99)


def clopper_pearson_upper(failures: int, n: int, confidence: float = 0.95) -> float:
    """One-sided Clopper-Pearson upper bound on a failure probability.

    With ``k`` failures in ``n`` trials, the bound ``p_u`` satisfies
    ``P(X <= k | p_u) = 1 - confidence``; for ``k = 0`` it is ``1 - (1 - confidence)^(1/n)``
    (about ``3/n`` at 95 %).
    """
    if n <= 0:
        return 1.0
    if failures >= n:
        return 1.0
    return float(beta.ppf(confidence, failures + 1, n - failures))


def zero_failure_samples(max_failure_probability: float, confidence: float = 0.95) -> int:
    """Fewest samples whose zero-failure Clopper-Pearson bound is ``<= max_failure_probability``.

    ``n = ceil(ln(1 - confidence) / ln(1 - p))``: with no failure in ``n`` samples,
    ``P_fail <= p`` holds at ``confidence`` (e.g. 299 samples for 1 % at 95 %).
    """
    if not (0.0 < max_failure_probability < 1.0 and 0.0 < confidence < 1.0):
        raise ValueError("expected 0 < max_failure_probability < 1 and 0 < confidence < 1")
    n = math.ceil(math.log1p(-confidence) / math.log1p(-max_failure_probability))
    while n > 1 and clopper_pearson_upper(0, n - 1, confidence) <= max_failure_probability:
        n -= 1  # guard against rounding in the logarithms
    while clopper_pearson_upper(0, n, confidence) > max_failure_probability:
        n += 1
    return int(n)


def clopper_pearson_interval(failures: int, n: int, confidence: float = 0.95
                             ) -> tuple[float, float]:
    """Two-sided Clopper-Pearson interval on a failure probability."""
    a = 1.0 - confidence
    lo = 0.0 if failures == 0 else float(beta.ppf(a / 2, failures, n - failures + 1))
    hi = 1.0 if failures == n else float(beta.ppf(1 - a / 2, failures + 1, n - failures))
    return lo, hi


def concat_metrics(results: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """Per-sample metrics of several point results, concatenated in plan order."""
    return {name: np.concatenate([np.asarray(r["metrics"][name]) for r in results])
            if results else np.array([]) for name in METRIC_NAMES}


def concat_samples(results: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """The sampled plant parameters, disturbances and amplitudes, concatenated."""
    keys = ("params", "disturbance_Nm", "amplitude_Nm")
    return {k: np.concatenate([np.asarray(r["samples"][k]) for r in results]) for k in keys}


def analyse(results: list[dict[str, Any]], criteria: dict[str, float],
            vertex_result: dict[str, Any] | None = None) -> dict[str, Any]:
    """Failure count and bound, quantiles, and the comparison with the box's vertices."""
    m = concat_metrics(results)
    n = int(m["diverged"].size)
    fails = sample_failures(m, criteria)
    k = int(fails.sum())
    out: dict[str, Any] = {
        "samples": n, "failures": k, "failure_rate": k / n if n else math.nan,
        "failure_upper_95": clopper_pearson_upper(k, n),
        "failure_interval_95": list(clopper_pearson_interval(k, n)) if n else [0.0, 1.0],
        "diverged": int(np.asarray(m["diverged"]).sum()),
        "quantiles": {}, "worst": {}, "worst_sample": {},
    }
    samples = concat_samples(results) if results else None
    for name in METRIC_NAMES:
        if name in ("diverged",):
            continue
        v = np.asarray(m[name], dtype=float)
        finite = v[np.isfinite(v)]
        out["quantiles"][name] = {f"p{int(q * 100)}": (float(np.quantile(finite, q))
                                                       if finite.size else math.nan)
                                  for q in QUANTILES}
        out["worst"][name] = worst(name, v)
        if samples is not None and v.size:
            idx = int(np.nanargmin(v) if name in LOWER_BOUND_METRICS else np.nanargmax(v)) \
                if not np.all(np.isnan(v)) else 0
            out["worst_sample"][name] = {
                "index": idx, "params": samples["params"][idx].tolist(),
                "disturbance_Nm": samples["disturbance_Nm"][idx].tolist(),
                "amplitude_Nm": samples["amplitude_Nm"][idx].tolist()}
    if vertex_result is not None:
        vw = vertex_result["summary"]["worst"]
        worse = []
        for name in METRIC_NAMES:
            if name in ("diverged", "diverged_at_s"):
                continue
            a, b = out["worst"].get(name), vw.get(name)
            if a is None or b is None or math.isnan(a) or math.isnan(b):
                continue
            larger_worse = name not in LOWER_BOUND_METRICS
            if (a > b * (1 + 1e-9)) if larger_worse else (a < b * (1 - 1e-9)):
                worse.append({"metric": name, "montecarlo": a, "vertices": b})
        out["vertex_worst"] = vw
        out["worse_than_vertices"] = worse
    return out
