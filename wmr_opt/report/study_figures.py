"""The figures of the study report, drawn from the analysis (never recomputing it).

Each function writes one PNG into the report folder and returns its file name (the
``src`` of the page's ``<img>``). Every figure has a title and axis labels with units.
"""

from __future__ import annotations

import itertools
import logging
import re
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LogNorm, Normalize  # noqa: E402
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


#: Most axis pairs drawn as heat maps, and most panels (combinations of the other axes)
#: per heat map.
MAX_HEATMAPS = 3
MAX_PANELS = 6
#: Most gain points drawn as rows of a one-axis heat map.
MAX_GAIN_ROWS = 30


def axis_label(name: str, axis: dict[str, Any]) -> str:
    """An axis label for a scenario axis: its name and the unit of its key.

    Parameters
    ----------
    name : str
        The axis's name (its dotted scenario key, or a combined axis's name).
    axis : dict
        The analysis's axis (``unit``, ``keys``).

    Returns
    -------
    str
        E.g. ``"measurement.latency_s [s]"``; ``"NAME [setting]"`` for a combined axis
        (its settings are listed in the report's spec).
    """
    if axis["keys"] != [name]:
        return f"{name} [setting]"
    return f"{name} [{axis['unit'] or '-'}]"


def gains_label(gains: dict[str, Any]) -> str:
    """A short text of a gain point (gamma, rho, eta [1/s], Phi, limit [N m]).

    Parameters
    ----------
    gains : dict
        The point's gains.

    Returns
    -------
    str
        E.g. ``"γ=5 ρ=7.5 η=7.5 Φ=0,0 lim=0"``.
    """
    def txt(v: Any) -> str:
        return ",".join(f"{x:g}" for x in v) if isinstance(v, list) and len(set(v)) > 1 \
            else f"{(v[0] if isinstance(v, list) else v):g}"
    return (f"γ={txt(gains['gamma'])} ρ={txt(gains['rho'])} η={txt(gains['eta'])} "
            f"Φ={txt(gains['boundary_layer'])} lim={txt(gains['wheel_torque_limit_Nm'])}")


def _cell_grid(cells: dict[tuple[str, str], tuple[float, str]], xs: list[str],
               ys: list[str]) -> tuple[np.ndarray, list[list[str]]]:
    grid = np.full((len(ys), len(xs)), np.nan)
    text = [["" for _ in xs] for _ in ys]
    for (x, y), (value, note) in cells.items():
        grid[ys.index(y), xs.index(x)] = value
        text[ys.index(y)][xs.index(x)] = note
    return grid, text


def _draw_heat(ax: plt.Axes, grid: np.ndarray, text: list[list[str]], xs: list[str],
               ys: list[str], vmin: float, vmax: float) -> Any:
    log = vmin > 0 and vmax / vmin > 20  # diverged conditions next to mm-level ones
    norm = LogNorm(vmin, vmax) if log else Normalize(vmin, vmax)
    im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis_r", norm=norm)
    ax.set_xticks(range(len(xs)), xs, rotation=30 if max(map(len, xs)) > 6 else 0,
                  ha="right" if max(map(len, xs)) > 6 else "center")
    ax.set_yticks(range(len(ys)), ys, fontsize=7 if len(ys) > 12 else 9)
    for i, row in enumerate(text):
        for j, note in enumerate(row):
            if note:
                ax.text(j, i, note, ha="center", va="center", fontsize=7, color="w",
                        bbox={"facecolor": "k", "alpha": 0.35, "lw": 0, "pad": 1})
    return im


def _range(values: list[float]) -> tuple[float, float]:
    v = np.array([x for x in values if np.isfinite(x)])
    if not v.size:
        return 0.0, 1.0
    lo, hi = float(v.min()), float(v.max())
    return lo, hi if hi > lo else lo + 1e-9


def _mm(value: float | None) -> float:
    return np.nan if value is None or not np.isfinite(value) else value * 1e3


def _stem(*names: str) -> str:
    return "conditions_" + "_".join(re.sub(r"[^A-Za-z0-9]+", "_", n).strip("_")
                                    for n in names)


def _pair_heatmap(a: dict[str, Any], x: str, y: str, folder: Path) -> str:
    """Best gain point's worst max error over the conditions (x, y), a panel per other."""
    axes, rows, table = a["axes"], a["points"], a["conditions"]["table"]
    others = [n for n in axes if n not in (x, y)]
    panels = list(itertools.product(*(axes[n]["labels"] for n in others)))[:MAX_PANELS]
    cells: list[dict[tuple[str, str], tuple[float, str]]] = [{} for _ in panels]
    values = []
    for entry in table:
        cond = entry["conditions"]
        key = tuple(cond[n] for n in others)
        if key not in panels or entry["best"] is None:
            continue
        v = _mm(rows[entry["best"]]["worst"]["max_error_m"])
        values.append(v)
        cells[panels.index(key)][(cond[x], cond[y])] = (
            v, f"{v:.3g}\n{entry['passed']}/{entry['points']} pass")
    vmin, vmax = _range(values)
    ncols = min(3, len(panels))
    nrows = -(-len(panels) // ncols)
    fig, grid_axes = plt.subplots(nrows, ncols, figsize=(4.6 * ncols + 1.2, 3.6 * nrows),
                                  squeeze=False)
    xs, ys = axes[x]["labels"], axes[y]["labels"]
    for k, panel in enumerate(panels):
        ax = grid_axes[k // ncols][k % ncols]
        grid, text = _cell_grid(cells[k], xs, ys)
        im = _draw_heat(ax, grid, text, xs, ys, vmin, vmax)
        ax.set_xlabel(axis_label(x, axes[x]))
        ax.set_ylabel(axis_label(y, axes[y]))
        ax.set_title(", ".join(f"{n} = {v}" for n, v in zip(others, panel, strict=True))
                     or "all conditions", fontsize=9)
        fig.colorbar(im, ax=ax, label="best worst-case max error [mm]")
    for k in range(len(panels), nrows * ncols):
        grid_axes[k // ncols][k % ncols].set_visible(False)
    fig.suptitle("Best gain point per condition: worst-case max position error [mm]\n"
                 "(cell: error, gain points passing every criterion / gain points)")
    return _png(fig, folder, _stem(x, y))


def _gains_heatmap(a: dict[str, Any], x: str, folder: Path) -> str:
    """Each gain point's worst max error under each setting of the one axis ``x``."""
    axis, rows = a["axes"][x], a["points"]
    ys: list[str] = []
    cells: dict[tuple[str, str], tuple[float, str]] = {}
    for r in rows:
        label = gains_label(r["gains"])
        if label not in ys:
            if len(ys) == MAX_GAIN_ROWS:
                continue
            ys.append(label)
        v = _mm(r["worst"]["max_error_m"])
        cells[(r["conditions"][x], label)] = (v, f"{v:.3g} {'pass' if r['passed'] else 'fail'}")
    vmin, vmax = _range([v for v, _ in cells.values()])
    xs = axis["labels"]
    fig, ax = plt.subplots(figsize=(2.0 * len(xs) + 4.5, 0.32 * len(ys) + 2.4))
    grid, text = _cell_grid(cells, xs, ys)
    im = _draw_heat(ax, grid, text, xs, ys, vmin, vmax)
    ax.set_xlabel(axis_label(x, axis))
    ax.set_ylabel("gain point (γ, ρ [1/s], η, Φ [m/s, rad/s], limit [N m])")
    ax.set_title("Worst-case max position error [mm] of each gain point per condition")
    fig.colorbar(im, ax=ax, label="worst-case max position error [mm]")
    return _png(fig, folder, _stem(x, "gains"))


def conditions_figures(analysis: dict[str, Any], folder: Path) -> list[str]:
    """Heat maps of a sweep over scenario axes.

    Over every pair of axes (at most :data:`MAX_HEATMAPS`), the best gain point's
    worst-case max error per condition, one panel per combination of the other axes (at
    most :data:`MAX_PANELS`); with a single axis, every gain point against its settings.

    Parameters
    ----------
    analysis : dict
        The sweep analysis (:func:`wmr_opt.study.sweep.analyse`) with ``axes`` and
        ``conditions``.
    folder : Path
        Report folder.

    Returns
    -------
    list of str
        File names of the figures.
    """
    names = list(analysis["axes"])
    if not analysis["points"]:
        return []
    if len(names) == 1:
        return [_gains_heatmap(analysis, names[0], folder)]
    pairs = list(itertools.combinations(names, 2))[:MAX_HEATMAPS]
    return [_pair_heatmap(analysis, x, y, folder) for x, y in pairs]
