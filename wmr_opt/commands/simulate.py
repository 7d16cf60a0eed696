"""``wmr-opt simulate SCENARIO.toml [--json] [--plot DIR]``."""

from __future__ import annotations

import dataclasses
import json
import textwrap
from pathlib import Path

import click
import numpy as np
from rich.console import Console
from rich.markup import escape
from rich.table import Table as RichTable

from wmr_opt.commands.common import cli_errors, tuned_scenario, writable_dir
from wmr_opt.config import dump_toml, json_ready, write_text_atomic
from wmr_opt.sim.metrics import METRIC_DESCRIPTIONS, METRIC_NAMES


def metrics_payload(result, scenario) -> dict:  # noqa: ANN001 - BatchResult, Scenario
    """The JSON object printed by ``--json`` and written as ``metrics.json``."""
    return {
        "samples": result.n_samples,
        "elapsed_s": result.elapsed_s,
        "backend": result.backend,
        "metrics": {name: json_ready(result.metrics[name]) for name in METRIC_NAMES},
        "units_note": "null marks a value that does not exist (e.g. never settled)",
        "scenario": scenario.resolved,
        "loop": scenario.measurement_record(),
    }


def loop_text(scenario) -> str:  # noqa: ANN001 - Scenario
    """One line naming the loop the run is in (ideal, or the camera and estimator)."""
    from wmr_opt.sim.measurement import describe_loop

    return describe_loop(scenario.measurement_record())


def _statistics(v: np.ndarray) -> list[str]:
    """min, median, p95 and max of one metric over the samples, as table cells.

    The 95th percentile is the nearest-rank one (``method="inverted_cdf"``: a value of the
    samples that 95 % of them do not exceed), so a metric that is inf in every sample
    (e.g. ``diverged_at_s`` when none diverged) reads inf, never NaN, and no interpolation
    between infinities raises a RuntimeWarning.
    """
    stats = (np.min(v), np.median(v), np.quantile(v, 0.95, method="inverted_cdf"), np.max(v))
    return [f"{x:.4g}" for x in stats]


#: The narrowest the meaning column may be beside the numbers [characters].
_MEANING_MIN_WIDTH = 28


def _summary(result, console: Console, scenario=None) -> None:  # noqa: ANN001
    """The metrics table; at a narrow console the meanings follow it as a legend.

    A metric's name is never wrapped or cut; the meaning column wraps, and where the
    console is too narrow for it beside the numbers (80 columns with four statistics),
    each meaning is printed below the table, wrapped, after its name.
    """
    n = result.n_samples
    loop = f"; {loop_text(scenario)}" if scenario is not None else ""
    name_width = max(len(name) for name in METRIC_NAMES)
    stat_columns = ("value",) if n == 1 else ("min", "median", "p95", "max")
    numbers_width = name_width + len(stat_columns) * 12 + 4
    beside = console.width >= numbers_width + _MEANING_MIN_WIDTH
    table = RichTable(title=f"{n} sample{'s' if n > 1 else ''}, {result.elapsed_s:.3f} s "
                            f"of simulation ({result.backend}){loop}")
    table.add_column("metric", no_wrap=True, min_width=name_width)
    for col in stat_columns:
        table.add_column(col, justify="right", no_wrap=True)
    if beside:
        table.add_column("meaning", overflow="fold", min_width=_MEANING_MIN_WIDTH)
    for name in METRIC_NAMES:
        v = result.metrics[name]
        if v.dtype == bool:
            cells = [f"{int(v.sum())} of {n}"] + ([""] * 3 if n > 1 else [])
        elif n == 1:
            cells = [f"{v[0]:.6g}"]
        else:
            cells = _statistics(v)
        table.add_row(name, *cells, *([escape(METRIC_DESCRIPTIONS[name])] if beside else []))
    console.print(table)
    if not beside:
        console.print("meaning:")
        indent = " " * (name_width + 4)
        for name in METRIC_NAMES:
            lines = textwrap.wrap(METRIC_DESCRIPTIONS[name],
                                  width=max(console.width - len(indent), 20))
            console.print(escape(f"  {name:<{name_width}}  {lines[0]}"), soft_wrap=True)
            for line in lines[1:]:
                console.print(escape(indent + line), soft_wrap=True)


@click.command("simulate")
@click.argument("scenario_file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object of results.")
@click.option("--plot", "plot_dir", type=click.Path(file_okay=False, path_type=Path),
              help="Write the figures (paper Figs. 11-19), metrics.json and the resolved "
                   "scenario into this folder.")
@click.option("--svg", is_flag=True, help="Figures as SVG instead of PNG.")
@click.option("--controller", "controller_file", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="A tuned controller config (tuned.toml from 'wmr-opt study "
                                 "run'): its gains, nominal model and uncertainty box replace "
                                 "the scenario's.")
@click.option("--unverified", is_flag=True,
              help="Accept a tuned config whose verification did not pass (said in every "
                   "output).")
@click.option("--other-loop", "--other-box", "other_box", is_flag=True,
              help="Accept a tuned config verified in another loop (ideal / camera, or "
                   "other [measurement] or [estimator] values) or under another "
                   "uncertainty box than the scenario's. --other-box is the old name.")
@click.option("--backend", type=click.Choice(["auto", "c", "numpy"]), default="auto",
              show_default=True, help="Compiled C kernel or the pure NumPy path.")
def simulate_command(scenario_file: Path, as_json: bool, plot_dir: Path | None, svg: bool,
                     controller_file: Path | None, unverified: bool, other_box: bool,
                     backend: str) -> None:
    """Simulate SCENARIO_FILE (TOML) and report per-sample metrics."""
    from wmr_opt.sim.scenario import load_scenario
    from wmr_opt.sim.settings import Samples

    with cli_errors(as_json):
        if plot_dir is not None:
            writable_dir(plot_dir, "--plot")
        scenario = load_scenario(scenario_file)
        scenario, warning = tuned_scenario(scenario, controller_file, unverified, other_box)
        record = plot_dir is not None or None
        if plot_dir is not None and scenario.sample_count > 1:
            record = None  # the figures show the first sample: record only when N is 1
        err_console = Console(stderr=True)
        with err_console.status(f"simulating {scenario.sample_count} sample(s) ...",
                                spinner="dots"):
            result = scenario.run(record=record, backend=backend)
        payload = metrics_payload(result, scenario)
        if warning is not None:
            payload["warning"] = warning
        if plot_dir is not None:
            plot_dir.mkdir(parents=True, exist_ok=True)
            write_text_atomic(plot_dir / "metrics.json", json.dumps(payload, indent=1))
            write_text_atomic(plot_dir / "scenario.resolved.toml",
                              dump_toml(scenario.resolved,
                                        header=f"Resolved from {scenario_file}"))
            if result.trace is None:
                single = dataclasses.replace(scenario, samples=Samples(1, scenario.samples.seed))
                result_plot = single.run(record=True, backend=backend)
            else:
                result_plot = result
            from wmr_opt.report.sim_figures import plot_run

            plot_run(result_plot.trace, scenario.robot, plot_dir, fmt="svg" if svg else "png")
        if as_json:
            click.echo(json.dumps(payload))
        else:
            _summary(result, Console(), scenario)
            if warning is not None:
                click.echo(f"warning: {warning}")
            if plot_dir is not None:
                click.echo(f"figures, metrics.json and scenario.resolved.toml in {plot_dir}")
