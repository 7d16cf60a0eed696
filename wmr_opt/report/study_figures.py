"""The figures of the study report, drawn from the analysis (never recomputing it).

Each function writes one PNG into the report folder and returns its file name (the
``src`` of the page's ``<img>``). Every figure has a title and axis labels with units.
"""

from __future__ import annotations

import logging
import re
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from wmr_opt.report.figures import save_figure  # noqa: E402
from wmr_opt.sim.metrics import METRIC_DESCRIPTIONS  # noqa: E402

logger = logging.getLogger(__name__)

#: Resolution of the report's PNGs [dots per inch].
REPORT_DPI = 110


def metric_label(name: str) -> str:
    """An axis label for a metric: its name and its unit in brackets.

    Parameters
    ----------
    name : str
        Metric name (a key of :data:`wmr_opt.sim.metrics.METRIC_DESCRIPTIONS`).

    Returns
    -------
    str
        E.g. ``"torque_variation_Nm_per_s [N m/s]"``; ``[-]`` for a dimensionless or
        unknown metric.
    """
    unit = re.search(r"\[([^\]]+)\]", METRIC_DESCRIPTIONS.get(name, ""))
    return f"{name} [{unit.group(1) if unit else '-'}]"


def _png(fig: plt.Figure, folder: Path, stem: str) -> str:
    return save_figure(fig, folder, stem, "png", dpi=REPORT_DPI).name


def sweep_figure(points: list[dict[str, Any]], pareto: list[int], folder: Path) -> str:
    """Scatter of the gain points: worst error vs worst peak torque, Pareto front marked.

    Parameters
    ----------
    points : list of dict
        The sweep analysis's points (``worst`` metrics, ``passed``).
    pareto : list of int
        Indices of the Pareto-optimal points.
    folder : Path
        Report folder.

    Returns
    -------
    str
        File name of the figure.
    """
    err = np.array([p["worst"]["max_error_m"] for p in points]) * 1e3
    peak = np.array([p["worst"]["peak_wheel_torque_Nm"] for p in points])
    chat = np.array([p["worst"]["torque_variation_Nm_per_s"] for p in points])
    passed = np.array([p["passed"] for p in points])
    front = np.array(pareto, dtype=int)
    fig, ax = plt.subplots(figsize=(7, 5))
    finite = np.isfinite(err) & np.isfinite(peak)
    sc = ax.scatter(peak[finite], err[finite], c=np.log10(np.maximum(chat[finite], 1e-3)),
                    cmap="viridis", marker="o", s=28)
    if passed.any():
        ax.scatter(peak[passed & finite], err[passed & finite], facecolors="none",
                   edgecolors="k", s=80, label="passes all criteria")
    if front.size:
        ax.scatter(peak[front], err[front], marker="x", c="r", s=60, label="Pareto front")
    ax.set_xlabel("worst-case peak wheel torque [N m]")
    ax.set_ylabel("worst-case max position error after rms_after_s [mm]")
    ax.set_yscale("log")
    ax.set_xscale("log")
    ax.set_title("Gain points: accuracy vs torque (colour: log10 torque variation [N m/s])")
    fig.colorbar(sc, ax=ax, label="log10 worst torque variation [N m/s]")
    ax.legend(loc="best")
    return _png(fig, folder, "sweep_pareto")


def histogram_figure(metrics: dict[str, Any], vertices: dict[str, Any] | None, folder: Path,
                     title: str) -> str:
    """Histograms of the sampled max position error and peak wheel torque.

    Parameters
    ----------
    metrics : dict
        Metric name -> per-sample values (all finished Monte Carlo chunks).
    vertices : dict or None
        The vertex analysis (its ``worst`` values are drawn as dashed lines).
    folder : Path
        Report folder.
    title : str
        Title prefix, also the file name's stem (spaces become underscores).

    Returns
    -------
    str
        File name of the figure.
    """
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, name, scale, label in ((axes[0], "max_error_m", 1e3, "max position error [mm]"),
                                   (axes[1], "peak_wheel_torque_Nm", 1.0,
                                    "peak wheel torque [N m]")):
        v = np.asarray(metrics[name], dtype=float) * scale
        v = v[np.isfinite(v)]
        ax.hist(v, bins=40, color="tab:blue", alpha=0.8)
        if vertices is not None:
            ax.axvline(vertices["worst"][name] * scale, color="r", ls="--",
                       label="worst vertex")
            ax.legend()
        ax.set_xlabel(label)
        ax.set_ylabel("number of samples")
        ax.set_title(f"{title}: {name}")
    return _png(fig, folder, f"{title.replace(' ', '_')}_histograms")


def search_figure(search: dict[str, Any], folder: Path) -> str:
    """Best metric per generation of the worst-case search, with its starting values.

    Parameters
    ----------
    search : dict
        The search analysis (``history``, ``start_values``, ``metric``).
    folder : Path
        Report folder.

    Returns
    -------
    str
        File name of the figure.
    """
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(np.arange(1, len(search["history"]) + 1), search["history"], "o-")
    for v, lab in zip(search["start_values"], ("worst vertex", "worst Monte Carlo sample"),
                      strict=False):
        ax.axhline(v, ls="--", lw=1, label=lab, color="r" if "vertex" in lab else "g")
    ax.set_xlabel("generation")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel(f"best {metric_label(search['metric'])}")
    ax.set_title("Worst-case search (differential evolution)")
    ax.legend()
    return _png(fig, folder, "worstcase_history")


def region_figure(rows: list[dict[str, Any]], folder: Path) -> str:
    """Map of the fraction of failing initial directions per offset and torque limit.

    Parameters
    ----------
    rows : list of dict
        The region analysis (``offset_m``, ``torque_limit_Nm``, ``failed``,
        ``directions``).
    folder : Path
        Report folder.

    Returns
    -------
    str
        File name of the figure.
    """
    offsets = sorted({r["offset_m"] for r in rows})
    limits = sorted({r["torque_limit_Nm"] for r in rows})
    grid = np.full((len(limits), len(offsets)), np.nan)
    for r in rows:
        grid[limits.index(r["torque_limit_Nm"]), offsets.index(r["offset_m"])] = \
            r["failed"] / r["directions"]
    fig, ax = plt.subplots(figsize=(7, 3.8))
    im = ax.imshow(grid, origin="lower", aspect="auto", cmap="Reds", vmin=0, vmax=1)
    ax.set_xticks(range(len(offsets)), [f"{o:g}" for o in offsets])
    ax.set_yticks(range(len(limits)), [("none" if v == 0 else f"{v:g}") for v in limits])
    ax.set_xlabel("initial offset from the reference start [m]")
    ax.set_ylabel("wheel-torque limit [N m]")
    ax.set_title("Fraction of initial directions that fail")
    fig.colorbar(im, ax=ax, label="failed fraction [-]")
    return _png(fig, folder, "region_failures")


def tune_figure(history: list[float], objective: str | None, folder: Path) -> str:
    """Penalised objective per evaluation of the Nelder–Mead refinement.

    Parameters
    ----------
    history : list of float
        Penalised objective of each evaluation, in order.
    objective : str or None
        The objective metric (for the axis unit); None if unknown.
    folder : Path
        Report folder.

    Returns
    -------
    str
        File name of the figure.
    """
    fig, ax = plt.subplots(figsize=(7, 3.5))
    h = np.array(history, dtype=float)
    ax.plot(np.arange(1, h.size + 1), h, ".", label="evaluation")
    ax.plot(np.arange(1, h.size + 1), np.minimum.accumulate(h), "-", label="best so far")
    ax.set_yscale("log")
    ax.set_xlabel("evaluation")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("penalised objective" + (f": {metric_label(objective)}" if objective
                                           else " [-]"))
    ax.set_title("Nelder–Mead refinement from the best grid point")
    ax.legend()
    return _png(fig, folder, "tune_history")
