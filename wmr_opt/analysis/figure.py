"""The border figure: predicted stability border over (latency, boundary layer), with points.

On a grid of (latency, boundary-layer scale) the loop is linearised for the checked plants:
the contour of spectral radius 1 is the stability border, and that of "every plant keeps
the required gain margin" the margin border (both can be windows: with a thin layer the
sampled loop also fails at too little latency, its flip mode at z = -1). The simulated
points (:func:`wmr_opt.analysis.check.check_points`) are drawn on top, filled
where the simulation stayed, crossed where it left the steady state.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wmr_opt.analysis.border import loop_at
from wmr_opt.analysis.check import loop_margins_radius
from wmr_opt.analysis.margins import meets_gain_margin
from wmr_opt.analysis.problem import LoopProblem, vertex_plants
from wmr_opt.errors import ConfigError


def stability_map(problem: LoopProblem, latencies_s: Sequence[float],
                  scales: Sequence[float], required: float = 2.0) -> dict[str, Any]:
    """Predicted stability over a (latency, layer scale) grid, for the problem's plants.

    Parameters
    ----------
    problem : LoopProblem
        The loop and the plants checked (its latency and layer scale are replaced).
    latencies_s : sequence of float
        Latencies [s].
    scales : sequence of float
        Factors on both boundary layers.
    required : float
        The gain margin of the second border.

    Returns
    -------
    dict
        ``latency_s`` (nL,), ``layer_scale`` (nS,), ``spectral_radius`` (nS, nL; the
        largest over the plants), ``meets_margin`` (nS, nL; every plant keeps
        ``required``), ``required_gain_margin``.
    """
    corners = len(vertex_plants(problem))
    radius = np.zeros((len(scales), len(latencies_s)))
    meets = np.zeros_like(radius, dtype=bool)
    for i, s in enumerate(scales):
        for j, latency in enumerate(latencies_s):
            p = problem.with_layer_scale(float(s)).with_latency(float(latency))
            try:
                loops = [loop_at(p, c) for c in range(corners)]
            except ConfigError:
                radius[i, j], meets[i, j] = np.inf, False
                continue
            radius[i, j] = max(loop_margins_radius(lp) for lp in loops)
            meets[i, j] = all(meets_gain_margin(lp, required) for lp in loops)
    return {"latency_s": [float(x) for x in latencies_s],
            "layer_scale": [float(s) for s in scales], "spectral_radius": radius.tolist(),
            "meets_margin": meets.tolist(), "required_gain_margin": required}


def plot_border(curves: dict[str, Any], points: Sequence[dict[str, Any]], path: Path,
                base_layer: tuple[float, float], title: str) -> Path:
    """Draw the border figure and write it to ``path`` (PNG or SVG by suffix).

    Parameters
    ----------
    curves : dict
        :func:`stability_map` output.
    points : sequence of dict
        :func:`~wmr_opt.analysis.check.check_points` output (may be empty).
    path : Path
        The file to write.
    base_layer : tuple of float
        The boundary layers at scale 1, (Phi1 [m/s], Phi2 [rad/s]), for the axis label.
    title : str
        The figure's title.

    Returns
    -------
    Path
        ``path``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    lat_ms = 1e3 * np.array(curves["latency_s"])
    scale = np.array(curves["layer_scale"])
    radius = np.minimum(np.array(curves["spectral_radius"], float), 10.0)
    meets = np.array(curves["meets_margin"], float)
    ax.contourf(lat_ms, scale, radius, levels=[0.0, 1.0], colors=["#d8ecd8"], alpha=0.8)
    ax.contour(lat_ms, scale, radius, levels=[1.0], colors="k", linewidths=1.5)
    ax.contour(lat_ms, scale, meets, levels=[0.5], colors="k", linestyles="--",
               linewidths=1.2)
    ax.plot([], [], "k-", label="predicted stability border (spectral radius 1)")
    ax.plot([], [], "k--", label=f"predicted gain-margin {curves['required_gain_margin']:g} "
                                 "border")
    marks = {"stable": ("o", "tab:green", "simulated: stays"),
             "unstable": ("x", "tab:red", "simulated: leaves / diverges"),
             "undecided": ("s", "tab:gray", "simulated: undecided")}
    for verdict, (marker, color, label) in marks.items():
        sel = [p for p in points if p["simulated"] == verdict]
        if sel:
            ax.scatter([1e3 * p["latency_s"] for p in sel], [p["layer_scale"] for p in sel],
                       marker=marker, color=color, label=label, zorder=3)
    pad = 0.03 * (lat_ms[-1] - lat_ms[0])
    ax.set_xlim(lat_ms[0] - pad, lat_ms[-1] + pad)
    ax.set_xlabel("latency L [ms]")
    ax.set_ylabel(f"boundary-layer scale (1 = Phi1 {base_layer[0]:g} m/s, "
                  f"Phi2 {base_layer[1]:g} rad/s)")
    ax.set_yscale("log")
    ax.set_title(title)
    ax.legend(fontsize=7, loc="lower right", framealpha=0.9)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
