"""``wmr-opt plan MAP``: shortest path, smoothed and timed, on a polygon map."""

from __future__ import annotations

import dataclasses
import json
import logging
import math
from collections.abc import Callable
from pathlib import Path

import click

from wmr_opt.commands.common import cli_errors
from wmr_opt.config import key_fields
from wmr_opt.errors import ConfigError
from wmr_opt.model.params import PlantBatch, RobotParams, UncertaintyBox
from wmr_opt.planning.geometry import PlanningMap, load_map
from wmr_opt.planning.pipeline import (
    PlanResult,
    plan_reference,
    plan_slow_pieces,
    plan_stops,
)
from wmr_opt.planning.timing import (
    TIMING_METHODS,
    PlanTiming,
    TimingReport,
    sample_profile,
    sample_trajectory,
    timing_plants,
)
from wmr_opt.planning.topp import TimingLimits
from wmr_opt.report.plan_figures import plot_plan, plot_speed_profile

logger = logging.getLogger(__name__)

#: The limit keys of :class:`TimingLimits`, each a ``--key-with-dashes`` flag.
LIMIT_KEYS = tuple(name for name, _s, _d, _r in key_fields(TimingLimits))


def _flag(key: str) -> str:
    return "--" + key.replace("_", "-")


def _limit_options(command: Callable) -> Callable:
    """Add one ``--key`` option per :class:`TimingLimits` key to ``command``.

    Help, unit and default come from the key's declaration, written nowhere else.
    """
    for name, spec, default, _required in reversed(key_fields(TimingLimits)):
        unit = f" [{spec.unit}]" if spec.unit else ""
        command = click.option(_flag(name), name, type=float,
                               help=f"{spec.help[0].upper()}{spec.help[1:]}{unit} "
                                    f"(default {default:g}).")(command)
    return command


def _with_flag_names(err: ConfigError) -> ConfigError:
    """The error with a leading limit key replaced by its flag (``--key (key):``)."""
    msg = str(err)
    for key in LIMIT_KEYS:
        for prefix in (f"timing.{key}:", f"{key}:"):
            if msg.startswith(prefix):
                return ConfigError(f"{_flag(key)} (timing.{key}):{msg[len(prefix):]}")
    return err


@dataclasses.dataclass(frozen=True)
class TimingRequest:
    """What ``--timing`` and the limit flags ask for.

    Attributes
    ----------
    method : str
        ``"cruise"`` or ``"optimal"``.
    limits : TimingLimits
        The limits (optimal only).
    robot : RobotParams
        Nominal robot (feed-forward torques; centre of the box).
    box : UncertaintyBox
        Uncertainty box of the robust torque limits.
    nominal_only : bool
        Bound the nominal plant's torques only.
    grid_points : int
        Nodes of the arc-length grid.
    """

    method: str = "cruise"
    limits: TimingLimits = dataclasses.field(default_factory=TimingLimits)
    robot: RobotParams = dataclasses.field(default_factory=RobotParams)
    box: UncertaintyBox = dataclasses.field(default_factory=UncertaintyBox)
    nominal_only: bool = False
    grid_points: int = 500

    def plan_timing(self) -> PlanTiming:
        """The request as the ``[timing]`` table :func:`plan_reference` takes."""
        return PlanTiming(self.method, self.grid_points, self.nominal_only, self.limits)


def timing_request(method: str | None, flags: dict[str, float | None], nominal_only: bool,
                   scenario_file: Path | None, grid_points: int | None,
                   map_timing: PlanTiming | None = None) -> TimingRequest:
    """Resolve the timing flags: defaults, the map's ``[timing]``, the scenario, flags.

    ``map_timing`` (the map's ``[timing]`` table) gives the method, grid points, nominal
    and limits where no flag does (``None`` for ``method`` and ``grid_points``: not
    given). A scenario gives the nominal robot (``[nominal]``, else ``[robot]``), the box
    (``[uncertainty]``) and, when positive, ``controller.wheel_torque_limit_Nm``.

    Raises
    ------
    ConfigError
        Naming the flag (and key) of a bad limit.
    """
    robot, box = RobotParams(), UncertaintyBox()
    base = map_timing or PlanTiming()
    method = base.method if method is None else method
    grid_points = base.grid_points if grid_points is None else grid_points
    nominal_only = nominal_only or base.nominal
    values: dict[str, float] = dataclasses.asdict(base.limits)
    if scenario_file is not None:
        from wmr_opt.sim.scenario import load_scenario

        scenario = load_scenario(scenario_file)
        robot, box = scenario.nominal, scenario.uncertainty
        if scenario.controller.wheel_torque_limit_Nm > 0:
            values["wheel_torque_limit_Nm"] = scenario.controller.wheel_torque_limit_Nm
    values.update({k: v for k, v in flags.items() if v is not None})
    try:
        limits = TimingLimits(**values)
    except ConfigError as err:
        raise _with_flag_names(err) from None
    if grid_points < 3:
        raise ConfigError(f"--grid-points: expected an integer >= 3, got {grid_points}")
    return TimingRequest(method, limits, robot, box, nominal_only, grid_points)


def plan_with_request(planning_map: PlanningMap, request: TimingRequest
                      ) -> tuple[PlanResult, TimingReport]:
    """The map's planned reference timed as ``request`` asks (:func:`plan_reference`).

    ``cruise`` keeps the map's ``speed_mps`` and ``max_accel_mps2``, as does a plan that
    holds its pose (start = goal) or stops and turns on the spot
    (:func:`~wmr_opt.planning.pipeline.optimal_timing_applies`): the same rule as the
    pipeline's plan stage and a scenario's ``plan`` reference.
    """
    try:
        return plan_reference(planning_map, request.plan_timing(), request.robot,
                              request.box)
    except ConfigError as err:
        raise _with_flag_names(err) from None


def bounds_exceeded(result: PlanResult) -> list[str]:
    """Names of the bounds the smoothed path does not meet (empty when within all).

    ``collision_free`` (the verification found a sample outside the free space),
    ``max_curvature_per_m`` and ``max_curvature_rate_per_m2`` (the map's bounds).
    """
    check, bounds = result.smoothed.check, result.map
    out = [] if check.collision_free else ["collision_free"]
    if check.max_curvature_per_m > bounds.max_curvature_per_m:
        out.append("max_curvature_per_m")
    if check.max_curvature_rate_per_m2 > bounds.max_curvature_rate_per_m2:
        out.append("max_curvature_rate_per_m2")
    return out


def plan_summary(result: PlanResult, sample_period_s: float,
                 timing: TimingReport | None = None, robot: RobotParams | None = None
                 ) -> dict:
    """The JSON document printed by ``wmr-opt plan --json``.

    ``samples`` has ``t_s``, ``x_m``, ``y_m``, ``heading_rad``, ``arc_length_m``,
    ``curvature_per_m``, ``speed_mps``, ``accel_mps2`` and ``wheel_torque_Nm`` (the
    nominal ``robot``'s feed-forward ``[right, left]`` [N m]); ``timing`` has ``method``,
    ``duration_s``, ``solve_s``, ``grid_points`` and ``binding`` (limit name to arc-length
    intervals [m]). ``smoothing_check`` has the verification's fields (containment,
    clearance, largest curvature, ``|d kappa / ds|`` and curvature jump, length) and
    ``bounds_exceeded`` names the map's bounds the smoothed path does not meet.
    ``stops`` lists where the robot comes to rest and turns on the spot
    (``arc_length_m`` [m], ``position_m`` ``[x, y]`` [m], ``turn_rad`` [rad],
    counter-clockwise positive; empty when it does not stop). ``slow_pieces`` lists where
    the cruise timing drives below ``cruise_speed_mps`` [m/s] because the path is sharper
    than the map's curvature bounds (``start_m``, ``end_m`` [m of arc length] and
    ``speed_mps``, the speed cap there; empty within the bounds and for optimal timing).
    """
    graph = result.planner.graph
    check = result.smoothed.check
    timing = timing or TimingReport("cruise", result.trajectory.duration_s)
    samples = sample_trajectory(result.trajectory, sample_period_s)
    samples.update(sample_profile(result.trajectory, sample_period_s,
                                  PlantBatch.single(robot or RobotParams())))
    return {
        "path": result.shortest.points.tolist(),
        "length_m": result.shortest.length_m,
        "smoothed_length_m": check.length_m,
        "smoothing": result.smoothed.method,
        "smoothing_margin_m": result.smoothed.margin_m,
        "duration_s": result.trajectory.duration_s,
        "min_clearance_m": check.min_clearance_m,
        "max_curvature_per_m": check.max_curvature_per_m,
        "max_curvature_rate_per_m2": check.max_curvature_rate_per_m2,
        "smoothing_check": check.as_dict(),
        "bounds_exceeded": bounds_exceeded(result),
        "stops": [stop.as_dict() for stop in plan_stops(result)],
        "cruise_speed_mps": result.map.speed_mps,
        "slow_pieces": ([dataclasses.asdict(piece) for piece in plan_slow_pieces(result)]
                        if timing.method == "cruise" else []),
        "graph": {"vertices": graph.n_nodes, "edges": graph.n_edges,
                  "build_s": graph.build_s, "query_s": result.shortest.query_s,
                  "visited": result.shortest.visited},
        "timing": timing.as_dict(),
        "samples": samples,
    }


def speed_figure_path(plot_file: Path) -> Path:
    """Where the speed-profile figure of ``--plot FILE`` goes: ``<stem>_speed<suffix>``."""
    return plot_file.with_name(f"{plot_file.stem}_speed{plot_file.suffix or '.png'}")


@click.command("plan")
@click.argument("map_file", metavar="MAP", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
@click.option("--plot", "plot_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Draw the map, graph, path and trajectory to this PNG/SVG file (optimal "
                   "timing: also the speed profile and torques to <stem>_speed<suffix>).")
@click.option("--sample-period-s", default=0.05, show_default=True, type=float,
              help="Sampling period of the trajectory in the JSON output [s].")
@click.option("--timing", "timing_method", type=click.Choice(TIMING_METHODS),
              help="cruise: the map's speed with ramps; optimal: minimum time under the "
                   "limits below (default: the map's [timing] method, else cruise).")
@_limit_options
@click.option("--nominal", "nominal_only", is_flag=True,
              help="Bound the nominal plant's torques only (default: every vertex of the "
                   "uncertainty box, disturbance included).")
@click.option("--scenario", "scenario_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Scenario whose robot, uncertainty box and wheel torque limit to use.")
@click.option("--grid-points", type=int,
              help="Nodes of the arc-length grid of the optimal timing (default: the map's "
                   "[timing] grid_points, else 500).")
def plan_command(map_file: Path, as_json: bool, plot_file: Path | None,
                 sample_period_s: float, timing_method: str | None, nominal_only: bool,
                 scenario_file: Path | None, grid_points: int | None, **limit_flags: float | None
                 ) -> None:
    """Plan the shortest collision-free path on MAP (TOML or JSON), smooth and time it.

    MAP has `bounds` = [xmin, ymin, xmax, ymax], `obstacles` = list of polygons ([x, y]
    in metres), `start`, `goal`, and optionally `robot_radius_m`, `clearance_m`,
    `speed_mps`, `start_heading_deg`, `max_curvature_per_m`, `max_accel_mps2`,
    `max_curvature_rate_per_m2` and a [timing] table (`method`, `grid_points`, `nominal`
    and the limit keys, e.g. `wheel_torque_limit_Nm`), used where no flag is given.
    `--timing optimal` re-times the smoothed path in minimum time under the limits.
    """
    with cli_errors(as_json=as_json):
        if plot_file is not None:
            from wmr_opt.commands.common import writable_file

            writable_file(plot_file, "--plot")
        if not (math.isfinite(sample_period_s) and sample_period_s > 0):
            raise ConfigError(f"--sample-period-s: expected a positive time in s, "
                              f"got {sample_period_s}")
        planning_map = load_map(map_file)
        request = timing_request(timing_method, limit_flags, nominal_only, scenario_file,
                                 grid_points, planning_map.timing)
        result, report = plan_with_request(planning_map, request)
        summary = plan_summary(result, sample_period_s, report, request.robot)
        speed_file = None
        if plot_file is not None:
            plot_plan(result, plot_file)
            if report.method == "optimal":
                speed_file = speed_figure_path(plot_file)
                plot_speed_profile(result, request.limits,
                                   timing_plants(request.robot, request.box,
                                                 request.nominal_only),
                                   request.robot, speed_file)
        if as_json:
            click.echo(json.dumps(summary))
        else:
            g = summary["graph"]
            click.echo(f"shortest path: {len(summary['path'])} points, "
                       f"{summary['length_m']:.4f} m; smoothed ({summary['smoothing']}): "
                       f"{summary['smoothed_length_m']:.4f} m, "
                       f"max curvature {summary['max_curvature_per_m']:.2f} 1/m, "
                       f"min clearance {summary['min_clearance_m'] * 1000:.2f} mm; "
                       f"duration {summary['duration_s']:.2f} s ({report.method} timing)")
            if summary["bounds_exceeded"]:
                click.echo("warning: the smoothed path exceeds "
                           + ", ".join(summary["bounds_exceeded"]) + " (see --json)")
            for stop in summary["stops"]:
                x, y = stop["position_m"]
                click.echo(f"stop: at s = {stop['arc_length_m']:.3f} m ({x:.3f}, {y:.3f}) m, "
                           f"turn on the spot by {math.degrees(stop['turn_rad']):.1f} deg")
            for piece in summary["slow_pieces"]:
                click.echo(f"slowed: s = {piece['start_m']:.3f}-{piece['end_m']:.3f} m to "
                           f"{piece['speed_mps']:.4g} m/s (sharper than the map's bounds; "
                           f"cruise {summary['cruise_speed_mps']:.4g} m/s elsewhere)")
            if report.method == "optimal":
                binds = ", ".join(k for k, v in report.binding.items() if v) or "none"
                click.echo(f"timing: {report.grid_points} grid points, solved in "
                           f"{report.solve_s:.2f} s; binding limits: {binds}")
            click.echo(f"graph: {g['vertices']} vertices, {g['edges']} edges, built in "
                       f"{g['build_s'] * 1000:.1f} ms; query {g['query_s'] * 1000:.2f} ms")
            if plot_file is not None:
                click.echo(f"figure: {plot_file}")
            if speed_file is not None:
                click.echo(f"figure: {speed_file}")
