"""Figures of the run's page that no single study draws.

The error envelope of the Monte Carlo samples over time, the camera-loop map with its
predicted border, and the gain sweep's heat maps.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402

from wmr_opt.report.figures import save_figure  # noqa: E402

logger = logging.getLogger(__name__)

REPORT_DPI = 110


def _png(fig: plt.Figure, folder: Path, stem: str) -> Path:
    return save_figure(fig, folder, stem, "png", dpi=REPORT_DPI)


def envelope_figure(t_s: np.ndarray, quantiles: dict[str, np.ndarray],
                    curves: dict[str, np.ndarray], samples: int, folder: Path) -> Path:
    """Quantile envelopes of the position error over time, with named single runs.

    Parameters
    ----------
    t_s : numpy.ndarray
        Time [s], shape (K,).
    quantiles : dict
        Label (``"p50"``...) -> position error [m] over time, shape (K,).
    curves : dict
        Label -> one run's position error [m] over time (the worst sample, the worst
        vertex...).
    samples : int
        How many samples the quantiles are taken over.
    folder : pathlib.Path
        Output folder.

    Returns
    -------
    pathlib.Path
    """
    fig, ax = plt.subplots(figsize=(8, 4.6))
    shades = {"p50": 0.55, "p90": 0.35, "p99": 0.2, "max": 0.1}
    ordered = sorted(quantiles, key=lambda k: list(shades).index(k) if k in shades else 9)
    lower = np.zeros_like(t_s)
    for label in ordered:
        q = 1e3 * np.asarray(quantiles[label])
        ax.fill_between(t_s, lower, q, color="tab:blue", alpha=shades.get(label, 0.1),
                        lw=0, label=f"{label} of {samples} samples")
        lower = q
    for (label, e), style in zip(curves.items(), ("r-", "k--", "m:", "g-."), strict=False):
        ax.plot(t_s, 1e3 * np.asarray(e), style, lw=1.1, label=label)
    ax.set_yscale("log")
    ax.set_ylim(bottom=max(1e-4, float(np.nanmin(1e3 * np.asarray(quantiles[ordered[0]])[
        t_s > 0.5 * t_s[-1]])) / 3) if len(t_s) else 1e-4)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("position error |p - p_ref| [mm]")
    ax.set_title("Monte Carlo: position error over time (quantile envelopes)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    return _png(fig, folder, "mc_error_envelope")


def _cell_class(worst_max_error_m: float | None) -> tuple[str, float]:
    """The cell's text and the value it is coloured by [mm]."""
    if worst_max_error_m is None or not math.isfinite(worst_max_error_m):
        return "diverged", math.nan
    mm = 1e3 * worst_max_error_m
    text = "1 mm" if mm <= 1.0 else "1 cm" if mm <= 10.0 else "no"
    return f"{mm:.3g}\n{text}", mm


def camera_map_figure(points: list[dict[str, Any]], axes: dict[str, Any],
                      borders: list[dict[str, Any]], folder: Path) -> Path | None:
    """Worst-case error of the paper's gains over (latency, rate) with the predicted border.

    One panel per estimator and boundary layer.

    Parameters
    ----------
    points : list of dict
        The camera sweep's points (``conditions``, ``gains``, ``worst``).
    axes : dict
        The sweep's scenario axes (``estimator``, ``measurement.camera_rate_hz``,
        ``measurement.latency_s`` with their labels).
    borders : list of dict
        :func:`wmr_opt.pipeline.stages.camera_border.predicted_border` output.
    folder : pathlib.Path
        Output folder.

    Returns
    -------
    pathlib.Path or None
        None when the sweep has no rate and latency axes.
    """
    rate_key, lat_key = "measurement.camera_rate_hz", "measurement.latency_s"
    if rate_key not in axes or lat_key not in axes:
        return None
    rates = axes[rate_key]["labels"]
    lats = axes[lat_key]["labels"]
    estimators = axes.get("estimator", {}).get("labels", [""])
    layers = sorted({tuple(p["gains"]["boundary_layer"]) for p in points})
    fig, grid = plt.subplots(len(layers), len(estimators), squeeze=False,
                             figsize=(3.6 * len(estimators) + 1.2, 2.9 * len(layers) + 0.6),
                             layout="constrained")
    norm = LogNorm(vmin=0.01, vmax=1000.0)
    image = None
    for r, layer in enumerate(layers):
        border = next((b for b in borders if tuple(b["boundary_layer"]) == layer), None)
        for c, est in enumerate(estimators):
            ax = grid[r][c]
            values = np.full((len(rates), len(lats)), np.nan)
            for p in points:
                cond = p["conditions"]
                if tuple(p["gains"]["boundary_layer"]) != layer or \
                        cond.get("estimator", "") != est:
                    continue
                i, j = rates.index(cond[rate_key]), lats.index(cond[lat_key])
                text, values[i, j] = _cell_class(p["worst"].get("max_error_m"))
                dark = not np.isfinite(values[i, j]) or values[i, j] > 100.0
                ax.text(j, i, text, ha="center", va="center", fontsize=6.5,
                        color="w" if dark else "k")
            image = ax.imshow(np.where(np.isnan(values), 1000.0, values), origin="lower",
                              cmap="RdYlGn_r", norm=norm, aspect="auto")
            if border is not None and "predict" not in est and "ekf" not in est:
                lat_ms = [1e3 * float(x) for x in lats]
                xs = [np.interp(1e3 * b, lat_ms, range(len(lats))) if math.isfinite(b)
                      and b <= float(lats[-1]) else np.nan
                      for b in border["border_latency_s"]]
                ax.plot(xs, range(len(rates)), "k^-", ms=5, lw=1.5,
                        label="predicted stability border")
                ax.legend(fontsize=6, loc="upper right")
            ax.set_xticks(range(len(lats)), [f"{1e3 * float(x):g}" for x in lats])
            ax.set_yticks(range(len(rates)), [f"{float(x):g}" for x in rates])
            ax.set_xlabel("latency [ms]")
            ax.set_ylabel("camera rate [Hz]")
            ax.set_title(f"{est}, Phi = ({layer[0]:g}, {layer[1]:g})", fontsize=8)
    fig.suptitle("Paper gains in the camera loop: worst-case max error [mm] after settling "
                 "(1 mm / 1 cm kept?)", fontsize=10)
    if image is not None:
        fig.colorbar(image, ax=grid, label="worst max error [mm]", shrink=0.8)
    return _png(fig, folder, "camera_map")


def _scalar(v: Any) -> float:
    return float(v[0]) if isinstance(v, (list, tuple)) else float(v)


def gain_heatmaps_figure(points: list[dict[str, Any]], pareto: list[int], chosen: int | None,
                         folder: Path) -> Path | None:
    """Worst-case max error over the gain grid: gamma x eta panels per rho and layer.

    Parameters
    ----------
    points : list of dict
        The sweep's points (``gains``, ``worst``, ``passed``).
    pareto : list of int
        Indices of the Pareto front.
    chosen : int or None
        Index of the chosen point (starred).
    folder : pathlib.Path
        Output folder.

    Returns
    -------
    pathlib.Path or None
        None without points.
    """
    if not points:
        return None
    gam = sorted({_scalar(p["gains"]["gamma"]) for p in points})
    eta = sorted({_scalar(p["gains"]["eta"]) for p in points})
    rho = sorted({_scalar(p["gains"]["rho"]) for p in points})
    lay = sorted({tuple(p["gains"]["boundary_layer"]) for p in points})
    fig, grid = plt.subplots(len(lay), len(rho), squeeze=False,
                             figsize=(3.3 * len(rho) + 1.4, 2.7 * len(lay) + 0.8),
                             layout="constrained")
    norm = LogNorm(vmin=1e-3, vmax=1e2)
    image = None
    for r, phi in enumerate(lay):
        for c, rh in enumerate(rho):
            ax = grid[r][c]
            vals = np.full((len(eta), len(gam)), np.nan)
            for k, p in enumerate(points):
                g = p["gains"]
                if tuple(g["boundary_layer"]) != phi or _scalar(g["rho"]) != rh:
                    continue
                i, j = eta.index(_scalar(g["eta"])), gam.index(_scalar(g["gamma"]))
                err = p["worst"].get("max_error_m")
                vals[i, j] = 1e3 * err if err is not None else np.nan
                mark = ("*" if k == chosen else "") + ("P" if k in pareto else "") + \
                    ("+" if p["passed"] else "")
                dark = not np.isfinite(vals[i, j]) or vals[i, j] > 3.0
                ax.text(j, i, f"{vals[i, j]:.2g}\n{mark}" if np.isfinite(vals[i, j])
                        else "div.", ha="center", va="center", fontsize=6.5,
                        color="w" if dark else "k")
            image = ax.imshow(np.where(np.isnan(vals), 1e2, np.clip(vals, 1e-3, 1e2)),
                              origin="lower", cmap="viridis_r", norm=norm, aspect="auto")
            ax.set_xticks(range(len(gam)), [f"{x:g}" for x in gam])
            ax.set_yticks(range(len(eta)), [f"{x:g}" for x in eta])
            ax.set_xlabel("gamma [1/s]")
            ax.set_ylabel("eta")
            ax.set_title(f"rho = {rh:g} 1/s, Phi = ({phi[0]:g}, {phi[1]:g})", fontsize=8)
    fig.suptitle("Worst-case max error [mm] over the 64 vertices (+ passes, P Pareto, "
                 "* chosen)", fontsize=10)
    if image is not None:
        fig.colorbar(image, ax=grid, label="worst max error [mm]", shrink=0.8)
    return _png(fig, folder, "gain_heatmaps")
