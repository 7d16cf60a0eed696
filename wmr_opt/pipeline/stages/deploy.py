"""Stage deploy: ``wmr_gains.h`` from the tuned config, and a hardware-in-the-loop check.

1. The tune stage's verified config is exported as the firmware's header
   (:mod:`wmr_opt.pipeline.stages.deploy_export`).
2. The tuned controller drives the emulated board (the firmware's own C code on a pty,
   :func:`wmr_opt.deploy.hil_check.lockstep_check`) for ``hil_duration_s`` on the run's
   scenario, and the same run is simulated; the stage compares the tracking and records
   the link's statistics.

The HIL path has no camera: the law on the PC sees the pose the board's encoders give
(dead reckoning with a one-period prediction). So the check runs the *ideal* loop with
encoder feedback, not the camera loop the config was verified in (what ``deploy hil
--other-loop`` accepts), and the simulation it is compared with is that same ideal loop.
Its control period is the tuned one when the link carries a command and a reply in it
with a 2 ms margin, else the shortest whole millisecond that it does (5 ms at 115200 baud
for a tuned 1 ms). Both choices are recorded and said in the report.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from wmr_opt.config import dump_toml, write_text_atomic
from wmr_opt.control.tuned import TunedConfig, load_tuned
from wmr_opt.deploy import protocol as p
from wmr_opt.deploy.emulator import gain_set_hash, wire_time_s
from wmr_opt.deploy.hil import PERIOD_MARGIN_S
from wmr_opt.deploy.hil_check import HilCheck, lockstep_check
from wmr_opt.deploy.plant import ENCODER_COUNTS_PER_REV
from wmr_opt.errors import ConfigError
from wmr_opt.pipeline.context import StageContext, StageSkippedError
from wmr_opt.pipeline.results import TuneOutput
from wmr_opt.pipeline.stages.deploy_export import export_header, header_gain_hash
from wmr_opt.report.deploy_figures import plot_hil_vs_sim
from wmr_opt.sim.scenario import Scenario, load_scenario

logger = logging.getLogger(__name__)

#: Scenario tables of a camera loop, left out of the HIL scenario (the ideal loop).
CAMERA_TABLES = ("measurement", "estimator", "samples")
#: Baud rates a serial port (and the emulator) takes [bit/s].
STANDARD_BAUDS = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600)


def tuned_config(ctx: StageContext) -> tuple[TunedConfig, str]:
    """The tune stage's verified config and its path relative to OUT.

    Parameters
    ----------
    ctx : StageContext
        The deploy stage.

    Returns
    -------
    tuned : TunedConfig
    rel : str

    Raises
    ------
    StageSkippedError
        When the tune stage did not run, was skipped, or found no verified config.
    """
    tune = TuneOutput.of(ctx.results.get("tune"))
    if tune.skipped is not None:
        raise StageSkippedError(f"the tune stage was skipped ({tune.skipped}), so there "
                                f"is no tuned config to deploy")
    if not tune.ran:
        raise StageSkippedError("the tune stage has not run, so there is no tuned config "
                                "to deploy")
    rel = tune.tuned
    if rel is None:
        candidate = tune.candidate
        raise StageSkippedError("tuning found no verified config (tuned = None"
                                + (f"; its unverified candidate is {candidate}" if candidate
                                   else "") + "); only a verified config is deployed")
    path = ctx.input_file(rel)
    if not path.is_file():
        raise StageSkippedError(f"the tuned config {rel} named by the tune stage is missing "
                                f"from {ctx.out}")
    return load_tuned(path), rel


def _settings(ctx: StageContext) -> dict[str, float]:
    """The stage's numeric settings, checked (ConfigError naming ``run.deploy.<key>``)."""
    s = ctx.settings
    checks = (("hil_duration_s", s["hil_duration_s"] > 0, "> 0 s"),
              ("baud", s["baud"] in STANDARD_BAUDS, f"one of {STANDARD_BAUDS} bit/s"),
              ("hil_control_period_s", s["hil_control_period_s"] >= 0, ">= 0 s (0: auto)"),
              ("slew_Nm_per_ms", s["slew_Nm_per_ms"] > 0, "> 0 N m/ms"),
              ("corrupted_frames", s["corrupted_frames"] >= 0, ">= 0"),
              ("tolerance_mm", s["tolerance_mm"] > 0, "> 0 mm"))
    for key, ok, expected in checks:
        if not ok:
            raise ConfigError(f"run.deploy.{key}: expected {expected}, got {s[key]!r}")
    return s


def hil_period(ctx: StageContext, tuned_period_s: float) -> tuple[float, float]:
    """The HIL run's control period and one command-and-reply cycle's wire time [s].

    Parameters
    ----------
    ctx : StageContext
        The deploy stage (``hil_control_period_s``, ``baud``).
    tuned_period_s : float
        The tuned config's control period [s].

    Returns
    -------
    period_s, cycle_s : float

    Raises
    ------
    ConfigError
        When a given period is not whole milliseconds or too short for the link.
    """
    baud = ctx.settings["baud"]
    cycle = wire_time_s(len(p.TorqueCmd(0, 0).encode(0))
                        + len(p.Status(0, 0, 0, 0, 0, 0).encode(0)), baud)
    shortest_ms = math.ceil((cycle + PERIOD_MARGIN_S) * 1e3 - 1e-9)
    chosen = float(ctx.settings["hil_control_period_s"])
    if chosen == 0.0:
        tuned_ms = tuned_period_s * 1e3
        ms = round(tuned_ms) if abs(tuned_ms - round(tuned_ms)) < 1e-9 else math.ceil(tuned_ms)
        return max(ms, shortest_ms) / 1e3, cycle
    if abs(chosen * 1e3 - round(chosen * 1e3)) > 1e-9 or round(chosen * 1e3) < shortest_ms:
        raise ConfigError(f"run.deploy.hil_control_period_s: expected whole milliseconds "
                          f">= {shortest_ms} ms (one cycle takes {cycle * 1e3:.3f} ms at "
                          f"{baud} baud, plus a {PERIOD_MARGIN_S * 1e3:g} ms margin), got "
                          f"{chosen!r} s")
    return chosen, cycle


def write_hil_scenario(ctx: StageContext, tuned: TunedConfig, period_s: float
                       ) -> tuple[Path, dict[str, Any]]:
    """The HIL run's scenario file: the run's scenario, the tuned controller, ideal loop.

    Parameters
    ----------
    ctx : StageContext
        The deploy stage.
    tuned : TunedConfig
        The tuned config (controller, nominal model and box are taken from it).
    period_s : float
        The HIL control period [s].

    Returns
    -------
    path : pathlib.Path
        ``ctx.folder/hil_scenario.toml`` (``wmr-opt deploy hil PATH --lockstep`` re-runs it).
    notes : dict
        ``rms_after_s`` and ``dropped`` (the scenario tables and values left out).
    """
    raw = ctx.spec.scenario_tables()
    dropped = [k for k in CAMERA_TABLES if raw.pop(k, None) is not None]
    doc = tuned.document
    raw["controller"] = {**copy.deepcopy(doc["controller"]), "control_period_s": period_s}
    raw["nominal"], raw["uncertainty"] = (copy.deepcopy(doc[k]) for k in ("nominal",
                                                                          "uncertainty"))
    dist = raw.setdefault("disturbance", {})
    if any(float(a) != 0.0 for a in dist.get("amplitude_Nm", [0.0, 0.0])):
        dist["amplitude_Nm"] = [0.0, 0.0]  # the emulated plant has the constant part only
        dropped.append("disturbance.amplitude_Nm")
    sim = raw.setdefault("simulation", {})
    duration = float(ctx.settings["hil_duration_s"])
    sim["duration_s"] = duration
    sim["rms_after_s"] = min(float(sim.get("rms_after_s", 5.0)), 0.5 * duration)
    path = ctx.folder / "hil_scenario.toml"
    write_text_atomic(path, dump_toml(raw, header=f"The deployment check's scenario: "
                                                  f"{ctx.spec.scenario_file} with the tuned "
                                                  f"controller, ideal loop"))
    return path, {"rms_after_s": sim["rms_after_s"], "dropped": dropped}


def _series(hil: HilCheck, sim: Any) -> dict[str, np.ndarray]:
    """Both runs per control period, and the distance between their poses."""
    ch = sim.trace.channels
    n = min(len(hil.series["t_s"]), sim.trace.t_s.size)
    if not np.allclose(hil.series["t_s"][:n], sim.trace.t_s[:n], atol=1e-9):
        raise ValueError("HIL and simulation sample different instants")
    series = {"t_s": sim.trace.t_s[:n],
              "hil_x_m": hil.series["x_m"][:n], "hil_y_m": hil.series["y_m"][:n],
              "sim_x_m": ch["x_m"][:n, 0], "sim_y_m": ch["y_m"][:n, 0],
              "hil_error_m": hil.series["error_m"][:n], "sim_error_m": ch["error_m"][:n, 0],
              **{f"{who}_tau{w}_Nm": src[:n] for w in "12" for who, src in
                 (("hil", hil.series[f"tau{w}_Nm"]), ("sim", ch[f"tau{w}_Nm"][:, 0]))}}
    series["position_difference_m"] = np.hypot(series["hil_x_m"] - series["sim_x_m"],
                                               series["hil_y_m"] - series["sim_y_m"])
    return series


def _run_numbers(metrics: dict, error_m: np.ndarray, tau: tuple[np.ndarray, np.ndarray],
                 slew_step_Nm: float) -> dict[str, Any]:
    """One run's row of the tracking table (lengths in mm, torques in N m)."""
    steps = np.max([np.abs(np.diff(t)) for t in tau], axis=0) if tau[0].size > 1 \
        else np.zeros(0)
    return {"max_error_mm": 1e3 * float(metrics["max_error_m"][0]),
            "rms_error_mm": 1e3 * float(metrics["rms_error_m"][0]),
            "max_error_run_mm": 1e3 * float(error_m.max()),
            "final_error_mm": 1e3 * float(error_m[-1]),
            "peak_torque_Nm": float(metrics["peak_wheel_torque_Nm"][0]),
            "slew_limited_periods": int(np.sum(steps > slew_step_Nm + 1e-9)),
            "diverged": bool(metrics["diverged"][0])}


def _tracking(hil: HilCheck, scenario: Scenario, tuned_period_s: float, slew_Nm_per_ms: float,
              folder: Path) -> tuple[dict, dict]:
    """Simulate the same run; the tracking comparison and the series of the figure.

    Also simulates the run at the tuned (verified) control period, to show what the HIL
    period alone changes; a period's command step beyond ``slew * period`` is one the
    board's slew limit spreads over more than one period.
    """
    sim = scenario.run(record=True)
    series = _series(hil, sim)
    period = scenario.controller.control_period_s
    slew_step = slew_Nm_per_ms * 1e3 * period
    diff = series["position_difference_m"]
    settled = series["t_s"] >= scenario.simulation.rms_after_s - 1e-12
    at_tuned = dataclasses.replace(scenario, controller=dataclasses.replace(
        scenario.controller, control_period_s=tuned_period_s)).run(record=True)
    ch = at_tuned.trace.channels
    tracking = {"max_position_difference_mm": 1e3 * float(diff.max()),
                "max_position_difference_at_s": float(series["t_s"][int(diff.argmax())]),
                "max_position_difference_settled_mm": 1e3 * float(diff[settled].max())
                if settled.any() else math.nan,
                "final_position_difference_mm": 1e3 * float(diff[-1]),
                "periods": int(diff.size),
                "hil": _run_numbers(hil.metrics, series["hil_error_m"],
                                    (series["hil_tau1_Nm"], series["hil_tau2_Nm"]), slew_step),
                "sim": _run_numbers(sim.metrics, series["sim_error_m"],
                                    (series["sim_tau1_Nm"], series["sim_tau2_Nm"]), slew_step),
                "sim_tuned_period": _run_numbers(
                    at_tuned.metrics, ch["error_m"][:, 0],
                    (ch["tau1_Nm"][:, 0], ch["tau2_Nm"][:, 0]),
                    slew_Nm_per_ms * 1e3 * tuned_period_s),
                "tuned_period_s": tuned_period_s}
    np.savez_compressed(folder / "hil_vs_sim.npz", **series)
    return tracking, series


def run(ctx: StageContext) -> dict[str, Any]:
    """Export the tuned config's header, run the lockstep HIL check, compare with simulation.

    Parameters
    ----------
    ctx : StageContext
        The stage.

    Returns
    -------
    dict
        ``tuned`` (path), ``header`` (:func:`~wmr_opt.pipeline.stages.deploy_export.
        export_header`), ``loop`` (what was verified and what the HIL check runs),
        ``tracking`` (HIL vs simulation [mm], peak torques [N m]), ``link`` (counters,
        round-trip times [ms], trips, handshake), ``checks`` and ``passed``, ``figure``,
        ``series`` and ``scenario_file`` (paths relative to OUT).
    """
    settings = _settings(ctx)
    tuned, tuned_rel = tuned_config(ctx)
    period, cycle = hil_period(ctx, tuned.controller.control_period_s)
    header = export_header(ctx, tuned, tuned_rel)
    path, notes = write_hil_scenario(ctx, tuned, period)
    scenario = load_scenario(path)
    runs_hash = gain_set_hash(scenario.controller_parameters())
    board_hash = header_gain_hash(ctx.input_file(header["file"]).read_text())
    ctx.say(f"HIL over the lockstep emulator: {settings['hil_duration_s']:g} s at "
            f"{period * 1e3:g} ms, ideal loop with encoder feedback")
    hil = lockstep_check(scenario, str(path), board_hash, settings["baud"],
                         settings["corrupted_frames"])
    tracking, series = _tracking(hil, scenario, tuned.controller.control_period_s,
                                 float(settings["slew_Nm_per_ms"]), ctx.folder)
    figure = plot_hil_vs_sim(series, settings["tolerance_mm"], ctx.folder)
    link = hil.link
    checks = {"gain_hash_of_header_is_tuned": header["hash_matches"],
              "gain_hash_of_hil_run_is_header": runs_hash == board_hash,
              "header_compiles_with_firmware": header["compile"]["ok"] is not False,
              "handshake_ok": link["handshake_ok"], "no_watchdog_trip":
                  link["watchdog_trips"] == 0,
              "no_frame_lost": link["lost"] == 0,
              "corrupted_frames_counted": link["board_bad_crc"] + link["board_bad_length"]
                  == link["corrupted_sent"],
              "not_diverged": not tracking["hil"]["diverged"],
              "within_tolerance": tracking["max_position_difference_mm"]
                  <= settings["tolerance_mm"]}
    measurement = tuned.verified_under.get("measurement", {})
    loop = {"verified_model": measurement.get("model"),
            "verified_camera_rate_hz": measurement.get("camera_rate_hz"),
            "verified_latency_s": measurement.get("latency_s"),
            "verified_estimator": measurement.get("estimator"),
            "verified_control_period_s": tuned.controller.control_period_s,
            "hil_model": "ideal loop, encoder odometry", "hil_control_period_s": period,
            "hil_duration_s": float(settings["hil_duration_s"]),
            "rms_after_s": notes["rms_after_s"], "dropped_tables": notes["dropped"],
            "encoder_counts_per_rev": ENCODER_COUNTS_PER_REV, "lockstep": True,
            "encoder_speed_step_mmps": 1e3 * 2 * math.pi * tuned.nominal.wheel_radius_m
            / ENCODER_COUNTS_PER_REV / period,
            "boundary_layer": list(tuned.controller.boundary_layer),
            "slew_Nm_per_ms": float(settings["slew_Nm_per_ms"]),
            "baud": settings["baud"], "cycle_wire_ms": 1e3 * cycle,
            "hil_wall_s": hil.elapsed_s}
    failed = [k for k, ok in checks.items() if not ok]
    ctx.say(f"HIL vs simulation: max position difference "
            f"{tracking['max_position_difference_mm']:.3f} mm (tolerance "
            f"{settings['tolerance_mm']:g} mm), RTT median {link['rtt_median_ms']:.3f} ms; "
            + (f"FAILED: {', '.join(failed)}" if failed else "all checks passed"))
    return {"tuned": tuned_rel, "tuned_sha256": tuned.hash, "header": header, "loop": loop,
            "tracking": tracking, "link": link, "checks": checks, "passed": not failed,
            "tolerance_mm": float(settings["tolerance_mm"]), "figure": ctx.rel(figure),
            "series": ctx.rel(ctx.folder / "hil_vs_sim.npz"), "scenario_file": ctx.rel(path)}
