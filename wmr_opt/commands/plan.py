"""``wmr-opt plan MAP``: shortest path, smoothed and timed, on a polygon map."""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path

import click
import numpy as np

from wmr_opt.commands.common import cli_errors
from wmr_opt.errors import ConfigError
from wmr_opt.planning.geometry import load_map
from wmr_opt.planning.pipeline import PlanResult, plan_path
from wmr_opt.planning.timing import sample_trajectory

logger = logging.getLogger(__name__)


def plan_summary(result: PlanResult, sample_period_s: float) -> dict:
    """The JSON document printed by ``wmr-opt plan --json``."""
    graph = result.planner.graph
    check = result.smoothed.check
    return {
        "path": result.shortest.points.tolist(),
        "length_m": result.shortest.length_m,
        "smoothed_length_m": check.length_m,
        "smoothing": result.smoothed.method,
        "smoothing_margin_m": result.smoothed.margin_m,
        "duration_s": result.trajectory.duration_s,
        "min_clearance_m": check.min_clearance_m,
        "max_curvature_per_m": check.max_curvature_per_m,
        "graph": {"vertices": graph.n_nodes, "edges": graph.n_edges,
                  "build_s": graph.build_s, "query_s": result.shortest.query_s,
                  "visited": result.shortest.visited},
        "samples": sample_trajectory(result.trajectory, sample_period_s),
    }


def plot_plan(result: PlanResult, out: Path) -> None:
    """Draw the map, grown obstacles, visibility graph, shortest path and trajectory."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import shapely

    fig, ax = plt.subplots(figsize=(8, 6))
    xmin, ymin, xmax, ymax = result.map.bounds
    ax.plot([xmin, xmax, xmax, xmin, xmin], [ymin, ymin, ymax, ymax, ymin], "k-", lw=1)
    for k, grown in enumerate(result.free.grown):
        for part in shapely.get_parts(grown):
            gx, gy = part.exterior.xy
            ax.fill(gx, gy, color="0.85", zorder=1, label="grown obstacle" if k == 0 else None)
    for k, raw in enumerate(result.free.raw):
        rx, ry = raw.exterior.xy
        ax.fill(rx, ry, color="0.45", zorder=2, label="obstacle" if k == 0 else None)
    g = result.planner.graph
    if g.n_edges:
        seg = np.stack([g.nodes[g.edge_i], g.nodes[g.edge_j]], axis=1)
        from matplotlib.collections import LineCollection

        ax.add_collection(LineCollection(seg, colors="tab:blue", linewidths=0.3, alpha=0.4,
                                         zorder=3, label="visibility graph"))
    pts = result.shortest.points
    ax.plot(pts[:, 0], pts[:, 1], "o-", color="tab:red", lw=1.2, ms=3, zorder=4,
            label=f"shortest path ({result.shortest.length_m:.3f} m)")
    t = np.linspace(0.0, result.trajectory.duration_s, 800)
    ref = result.trajectory.evaluate(t)
    ax.plot(ref.x[0], ref.y[0], "-", color="tab:green", lw=1.5, zorder=5,
            label=f"smoothed ({result.smoothed.method}, {result.smoothed.check.length_m:.3f} m)")
    ax.plot(*result.map.start, "ks", zorder=6)
    ax.plot(*result.map.goal, "k*", ms=10, zorder=6)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Visibility graph, Dijkstra shortest path and smoothed trajectory")
    ax.legend(loc="best", fontsize=8)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp" + out.suffix)
    fig.savefig(tmp, dpi=150, format=out.suffix.lstrip(".") or "png")
    plt.close(fig)
    tmp.replace(out)


@click.command("plan")
@click.argument("map_file", metavar="MAP", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
@click.option("--plot", "plot_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Draw the map, graph, path and trajectory to this PNG/SVG file.")
@click.option("--sample-period-s", default=0.05, show_default=True, type=float,
              help="Sampling period of the trajectory in the JSON output [s].")
def plan_command(map_file: Path, as_json: bool, plot_file: Path | None,
                 sample_period_s: float) -> None:
    """Plan the shortest collision-free path on MAP (TOML or JSON), smooth and time it.

    MAP has `bounds` = [xmin, ymin, xmax, ymax], `obstacles` = list of polygons ([x, y]
    in metres), `start`, `goal`, and optionally `robot_radius_m`, `clearance_m`,
    `speed_mps`, `start_heading_deg`, `max_curvature_per_m`, `max_accel_mps2`.
    """
    with cli_errors(as_json=as_json):
        if not (math.isfinite(sample_period_s) and sample_period_s > 0):
            raise ConfigError(f"--sample-period-s: expected a positive time in s, "
                              f"got {sample_period_s}")
        result = plan_path(load_map(map_file))
        summary = plan_summary(result, sample_period_s)
        if plot_file is not None:
            plot_plan(result, plot_file)
        if as_json:
            click.echo(json.dumps(summary))
        else:
            g = summary["graph"]
            click.echo(f"shortest path: {len(summary['path'])} points, "
                       f"{summary['length_m']:.4f} m; smoothed ({summary['smoothing']}): "
                       f"{summary['smoothed_length_m']:.4f} m, "
                       f"max curvature {summary['max_curvature_per_m']:.2f} 1/m, "
                       f"min clearance {summary['min_clearance_m'] * 1000:.2f} mm; "
                       f"duration {summary['duration_s']:.2f} s")
            click.echo(f"graph: {g['vertices']} vertices, {g['edges']} edges, built in "
                       f"{g['build_s'] * 1000:.1f} ms; query {g['query_s'] * 1000:.2f} ms")
            if plot_file is not None:
                click.echo(f"figure: {plot_file}")
