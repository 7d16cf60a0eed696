"""``wmr-opt analyze SCENARIO.toml [--json] [--plot DIR]``: where the camera loop loses stability.

Thin: the scenario is read, turned into a :class:`~wmr_opt.analysis.problem.LoopProblem`
(steady motion on its circle or line, the camera's rate and latency), analysed by
:func:`wmr_opt.analysis.summary.analyze`, and printed. ``--plot`` adds the border figure,
with points simulated by the simulator's C kernel (:func:`kernel_simulator`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import click
import numpy as np
from threadpoolctl import threadpool_limits

from wmr_opt.commands.common import cli_errors, writable_dir
from wmr_opt.config import json_ready, write_text_atomic
from wmr_opt.errors import ConfigError
from wmr_opt.study.loop_problem import motion_of, problem_of  # noqa: F401 - re-exported


def kernel_simulator(reference: Any, inputs: Any, timing: Any, duration_s: float, *,
                     accel_estimate: str = "nominal", max_step_s: float = 1e-3,
                     error_bound_m: float = 0.5) -> Any:
    """:func:`wmr_opt.analysis.loopsim.simulate_sampled_loop`, run by the simulator's C kernel.

    The camera loop of :mod:`wmr_opt.sim` with the ``"ideal"`` estimator and no noise, at a
    control period of ``max_step_s``; frame and torque instants are rounded to it, and the
    torque is zero until the first frame arrives (``inputs.initial_torque_Nm`` is not
    used). Returns the same :class:`~wmr_opt.analysis.loopsim.LoopSimResult`.
    """
    from wmr_opt.analysis.loopsim import LoopSimResult
    from wmr_opt.control.estimator import EstimatorConfig
    from wmr_opt.model.params import PlantBatch
    from wmr_opt.sim.batch import BatchInputs, RunSettings, simulate_batch
    from wmr_opt.sim.camera import CameraLoop
    from wmr_opt.sim.measurement import MeasurementModel, NoiseGrid

    max_step_s = timing.law_period_s or max_step_s
    camera = CameraLoop(MeasurementModel(camera_rate_hz=1.0 / timing.period_s,
                                         latency_s=timing.latency_s),
                        EstimatorConfig(kind="ideal", predict=timing.predict),
                        NoiseGrid.constant(0.0), float(inputs.nominal[2]),
                        float(inputs.nominal[3]))
    settings = RunSettings(duration_s=duration_s, step_s=max_step_s,
                           control_period_s=max_step_s, rms_after_s=0.0,
                           error_bound_m=error_bound_m, accel_estimate=accel_estimate,
                           camera=camera)
    batch = BatchInputs(PlantBatch(inputs.plants, inputs.disturbance_Nm), inputs.cpar,
                        inputs.initial_state)
    result = simulate_batch(reference, batch, settings, record=True)
    tr = result.trace
    frames = np.arange(0.0, duration_s + 1e-9, timing.period_s)
    idx = np.minimum(np.rint(frames / max_step_s).astype(int), tr.t_s.size - 1)
    x, y = tr.channels["x_m"][idx], tr.channels["y_m"][idx]
    xr, yr, phr = (tr.reference.x[0][idx], tr.reference.y[0][idx], tr.reference.phi[0][idx])
    dx, dy = x - xr[:, None], y - yr[:, None]
    c, s = np.cos(phr)[:, None], np.sin(phr)[:, None]
    path = np.stack([c * dx + s * dy, -s * dx + c * dy], axis=2)
    diverged = np.asarray(result.metrics["diverged"], bool)
    return LoopSimResult(t_s=tr.t_s[idx], error_m=np.hypot(dx, dy), path_error_m=path,
                         diverged=diverged, final_state=result.final_state)


def _fmt(value: Any, spec: str = ".3g") -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) \
        else format(value, spec)


def _margin_text(margins: dict[str, Any], stable: bool, unit: str, spec: str,
                 missing: str) -> str:
    """Margins per channel; a missing one (JSON null) said in words, not as ``-``.

    A margin is null where it does not exist: no gain crossover (phase margin; a gain
    margin found no instability up to the search limit) when the loop is stable, or an
    unstable closed loop.
    """
    given = [f"{k} {format(v, spec)}{unit}" for k, v in margins.items() if v is not None]
    absent = [k for k, v in margins.items() if v is None]
    if not absent:
        return ", ".join(given)
    why = missing if stable else "undefined: the closed loop is unstable"
    return ", ".join([*given, f"{' and '.join(absent)} none ({why})"])


def _loop_lines(name: str, rep: dict[str, Any]) -> list[str]:
    pole = rep["dominant_poles"][0]
    gm = _margin_text(rep["gain_margin"], rep["stable"], "", ".3g",
                      "no instability up to the search limit")
    pm = _margin_text(rep["phase_margin_deg"], rep["stable"], " deg", ".1f",
                      "the loop gain never crosses 1")
    return [f"{name}: {'stable' if rep['stable'] else 'UNSTABLE'}, spectral radius "
            f"{rep['spectral_radius']:.4f}; dominant pole z = {pole['z_re']:.4f} "
            f"{pole['z_im']:+.4f}j (s = {pole['s_re_1ps']:.3g} {pole['s_im_radps']:+.3g}j "
            f"1/s)",
            f"  gain margin (loop broken at the torques): {gm}; phase margin: {pm}"]


def summary_lines(out: dict[str, Any], notes: list[str]) -> list[str]:
    """The human-readable report of ``wmr-opt analyze`` (one string per line)."""
    t, m, r = out["timing"], out["motion"], out["surface_rates"]
    lines = [f"loop: update period {1e3 * t['period_s']:.4g} ms, latency "
             f"{1e3 * t['latency_s']:.4g} ms ({t['whole_periods']} periods + "
             f"{1e3 * t['fraction_s']:.4g} ms), {'with' if t['predict'] else 'no'} "
             f"prediction; reference {m['speed_mps']:g} m/s, curvature "
             f"{m['curvature_1pm']:g} 1/m",
             f"per surface alone: lambda1 T = {r['lambda1_T']:.3g}, lambda2 T = "
             f"{r['lambda2_T']:.3g} (< 1: each stable with one frame of delay)"]
    lines += _loop_lines("scenario plant", out["scenario_plant"])
    w = out["worst_vertex"]
    p = w["params"]
    lines += _loop_lines(f"worst corner {w['index']} of {w['corners']} (m {p['mass_kg']:.4g} "
                         f"kg, I {p['yaw_inertia_kgm2']:.4g} kg m^2, r "
                         f"{p['wheel_radius_m']:.4g} m, b {p['half_track_m']:.4g} m, d "
                         f"{w['disturbance_Nm']} N m; {w['stable_corners']} corners stable)",
                         w)
    if "borders" in out:
        b = out["borders"]
        lat, lay, gain = (b["largest_latency"], b["smallest_boundary_layer"],
                          b["largest_gain_scale"])
        window = lat.get("window_start_s")
        lines += [f"borders at gain margin {b['required_gain_margin']:g} (every corner):",
                  f"  largest latency {_fmt(lat['latency_s'] and 1e3 * lat['latency_s'])} ms"
                  + (f" (from {1e3 * window:.3g} ms: less also fails)" if window else "")
                  + f", corner {lat['vertex']}",
                  f"  smallest boundary layer x{_fmt(lay['scale'])} = "
                  f"{[_fmt(v) for v in lay['boundary_layer']]}, corner {lay['vertex']}",
                  f"  largest gain scale x{_fmt(gain['scale'])} on gamma, rho, eta, corner "
                  f"{gain['vertex']}"]
    lines += [f"note: {n}" for n in notes]
    lines.append(f"analysis took {out['elapsed_s']:.2f} s")
    return lines


def write_plot(problem: Any, scenario: Any, plot_dir: Path, required: float) -> dict:
    """The border figure of the scenario's plant, with kernel-simulated points."""
    from wmr_opt.analysis.check import check_points
    from wmr_opt.analysis.figure import plot_border, stability_map
    from wmr_opt.model.params import PlantBatch

    d = np.asarray(scenario.disturbance.constant_Nm, float)
    own = problem.with_plants(PlantBatch.single(scenario.robot, tuple(d)))
    top = max(0.25 if problem.timing.predict else 0.08, 2.0 * problem.timing.latency_s)
    grid = stability_map(own, np.linspace(0.0, top, 41), np.geomspace(0.2, 5.0, 25), required)
    lat = np.round(np.linspace(0.0, top, 9), 3)  # the kernel rounds to 1 ms
    pts = [(float(x), float(s)) for x in lat for s in np.geomspace(0.25, 4.0, 5)]
    points = check_points(own, scenario.robot.as_vector(), d, pts, simulator=kernel_simulator)
    title = (f"{1 / problem.timing.period_s:.3g} Hz, "
             f"{'with' if problem.timing.predict else 'no'} prediction: scenario plant")
    plot_border(grid, points, plot_dir / "border.png", problem.controller.boundary_layer, title)
    return {"map": grid, "points": points}


@click.command("analyze")
@click.argument("scenario_file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object of results.")
@click.option("--plot", "plot_dir", type=click.Path(file_okay=False, path_type=Path),
              help="Write the border figure (latency x boundary layer, with points "
                   "simulated by the C kernel) and analysis.json into this folder.")
@click.option("--gain-margin", "required", type=float, default=2.0, show_default=True,
              help="The gain margin the borders keep at every corner of the box.")
@click.option("--no-borders", is_flag=True, help="Skip the border searches (the slow part).")
def analyze_command(scenario_file: Path, as_json: bool, plot_dir: Path | None,
                    required: float, no_borders: bool) -> None:
    """Predict where SCENARIO_FILE's sampled, delayed camera loop loses stability."""
    from wmr_opt.analysis.summary import analyze
    from wmr_opt.sim.scenario import load_scenario

    with cli_errors(as_json):
        if plot_dir is not None:
            writable_dir(plot_dir, "--plot")
        if not (math.isfinite(required) and required >= 1.0):
            raise ConfigError(f"--gain-margin: expected a number >= 1, got {required}")
        scenario = load_scenario(scenario_file)
        problem, notes = problem_of(scenario)
        # The loop's matrices are small: BLAS threads only contend for the cores (the 25 Hz
        # example on a 2-core machine: 2.4 s without borders and 29 s with them in one
        # thread, 9.1 s and 50 s with OpenBLAS's default threads).
        with threadpool_limits(1, user_api="blas"):
            out = analyze(problem, scenario.robot.as_vector(),
                          np.asarray(scenario.disturbance.constant_Nm, float), required,
                          with_borders=not no_borders)
            payload = {"analysis": out, "notes": notes, "scenario": scenario.resolved}
            if plot_dir is not None:
                payload["border_map"] = json_ready(write_plot(problem, scenario, plot_dir,
                                                              required))
                write_text_atomic(plot_dir / "analysis.json", json.dumps(payload, indent=1))
        if as_json:
            click.echo(json.dumps(payload))
        else:
            for line in summary_lines(out, notes):
                click.echo(line)
            if plot_dir is not None:
                click.echo(f"border.png and analysis.json in {plot_dir}")
