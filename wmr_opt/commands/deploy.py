"""``wmr-opt deploy ...``: talk to the PIC (or its emulator) over wmr-link."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from wmr_opt.commands.common import cli_errors, tuned_scenario


@click.group("deploy")
def deploy_group() -> None:
    """Take a controller to the robot: emulate the board, ping it, run hardware in the loop."""


@deploy_group.command("emulate")
@click.option("--scenario", "scenario_file", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="Scenario whose robot, initial state and disturbance the "
                                 "emulated board drives, and whose gains it serves (default: "
                                 "the paper robot at rest, gain hash 0).")
@click.option("--controller", "controller_file",
              type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="A tuned controller config (tuned.toml): the board reports its gain-set "
                   "hash, as one flashed with its 'deploy export' header would, so 'deploy hil "
                   "--controller' with it arms (the law itself runs on the PC).")
@click.option("--baud", type=int, default=115200, show_default=True,
              help="Baud rate whose wire time the emulator paces replies at.")
def emulate_command(scenario_file: Path | None, controller_file: Path | None,
                    baud: int) -> None:
    """Run the firmware's C code on a pseudo-terminal; print its device path, serve until ^C."""
    from wmr_opt.deploy.emulator import serve

    with cli_errors():
        serve(scenario_file, baud, controller_path=controller_file)


@deploy_group.command("ping")
@click.option("--port", required=True, help="Serial device, e.g. /dev/ttyUSB0 or /dev/pts/N.")
@click.option("--baud", type=int, default=115200, show_default=True, help="Baud rate.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def ping_command(port: str, baud: int, as_json: bool) -> None:
    """HELLO handshake only (never arms): protocol version, build, gain hash, link counters.

    ``stats`` are the PC side's: frames received good, bad (CRC or length) and dropped
    (undecodable, or requests left unanswered).
    """
    from wmr_opt.deploy import protocol as p
    from wmr_opt.deploy.link import Link

    with cli_errors(as_json), Link(port, baud) as link:
        hello = link.handshake()
        summary = link.summary()
    result = {"protocol_version": hello.version, "firmware_build": hello.build_id,
              "gain_hash": hello.gain_hash, "armed": bool(hello.flags & p.FLAG_ARMED),
              "stats": {k: summary[k] for k in ("good", "bad", "dropped")}}
    if as_json:
        click.echo(json.dumps(result))
        return
    click.echo(f"{port}: wmr-link v{hello.version}, firmware build 0x{hello.build_id:08X}, "
               f"gain hash 0x{hello.gain_hash:08X}, flags 0x{hello.flags:02X}, "
               f"rtt {summary['rtt_p50_ms']:.2f} ms")


#: Exit status of ``deploy hil`` for each way a run fails (see ``deploy hil --help``).
HIL_EXIT_CODES = {"diverged": 5, "watchdog_tripped": 6, "lost_replies": 7}


@deploy_group.command("hil")
@click.argument("scenario_file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--port", default=None, help="Serial device of the board (or an emulator); "
                                           "without it an emulator is started for the run.")
@click.option("--baud", type=int, default=115200, show_default=True, help="Baud rate.")
@click.option("--controller", "controller_file", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="A tuned controller config whose gains replace the "
                                 "scenario's (the board must report its gain hash: "
                                 "'deploy emulate --controller' or a board flashed with its "
                                 "'deploy export' header). Its control period must be one "
                                 "the link carries (>= 4.9 ms at 115200 baud).")
@click.option("--unverified", is_flag=True,
              help="Accept a tuned config whose verification did not pass (said in the "
                   "output).")
@click.option("--other-loop", "--other-box", "other_loop", is_flag=True,
              help="Accept a tuned config verified in another loop (ideal / camera, or "
                   "other [measurement] or [estimator] values) or under another "
                   "uncertainty box than this run's. HIL runs the encoder loop, so a config "
                   "verified in the camera loop needs it. --other-box is the old name.")
@click.option("--lockstep", is_flag=True,
              help="Emulator only: simulated time, the board's clock advancing one control "
                   "period per torque command (reproducible on a loaded machine; the wire's "
                   "timing is not modelled).")
@click.option("--max-lost", "max_lost", default=None, metavar="N|P%",
              help="Lost STATUS replies the run may have: a count, or a percentage of its "
                   "torque commands; one more stops it and fails it. [default: 0 with "
                   "--lockstep, 1% in real time]")
@click.option("--json", "as_json", is_flag=True,
              help="Print the object of 'simulate --json' plus 'link', 'passed', 'failure', "
                   "'failure_message' and 'stopped_at_s'.")
def hil_command(scenario_file: Path, port: str | None, baud: int, controller_file: Path | None,
                unverified: bool, other_loop: bool, lockstep: bool, max_lost: str | None,
                as_json: bool) -> None:
    """Hardware in the loop: the law on the PC, torques over the link, encoders back.

    Runs in real time at the scenario's control period for the scenario's duration (or, with
    --lockstep, in the emulator's simulated time). The run fails, stops, and says at which
    time and why, when the board's watchdog trips, the run diverges, or more replies are
    lost than --max-lost allows; the metrics printed then cover only the part that ran.

    \b
    Exit status:
      0  the run went to its end
      2  invalid input (a file, a period the link cannot carry), or a board
         that refuses to arm or does not answer
      5  the run diverged
      6  the board's watchdog tripped
      7  more replies were lost than --max-lost allows
    """  # noqa: D301 - \b keeps click from rewrapping the table
    import types

    from wmr_opt.commands.simulate import metrics_payload
    from wmr_opt.deploy.hil import LossLimit, run_hil
    from wmr_opt.sim.metrics import METRIC_NAMES
    from wmr_opt.sim.scenario import load_scenario

    with cli_errors(as_json):
        limit = LossLimit.parse(max_lost) if max_lost is not None else None
        scenario = load_scenario(scenario_file)
        scenario, warning = tuned_scenario(scenario, controller_file, unverified, other_loop,
                                           hil=True)
        result = run_hil(scenario, port, baud, scenario_path=str(scenario_file),
                         lockstep=lockstep, max_lost=limit,
                         controller_path=None if controller_file is None
                         else str(controller_file))
    shim = types.SimpleNamespace(n_samples=1, elapsed_s=result.elapsed_s, backend="hil",
                                 metrics=result.metrics)
    payload = metrics_payload(shim, scenario)
    payload["link"] = result.link
    payload.update(passed=result.passed, failure=result.failure,
                   failure_message=result.failure_message, stopped_at_s=result.stopped_at_s)
    if warning is not None:
        payload["warning"] = warning
    code = HIL_EXIT_CODES[result.failure] if result.failure else 0
    if as_json:
        click.echo(json.dumps(payload))
        if code:
            sys.exit(code)
        return
    if result.passed:
        click.echo(f"deploy hil: passed ({result.duration_s:g} s, "
                   f"{result.link['torque_commands']} torque commands, "
                   f"{result.link['lost_frames']} replies lost)")
    else:
        click.echo(f"deploy hil: FAILED: {result.failure_message}")
        click.echo(f"metrics of the {result.stopped_at_s:g} s that ran (a stopped run: not a "
                   f"result):")
    for name in METRIC_NAMES:
        click.echo(f"{name:<28} {float(result.metrics[name][0]):.6g}")
    click.echo("link: " + ", ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}"
                                    for k, v in result.link.items()))
    if warning is not None:
        click.echo(f"warning: {warning}")
    if not result.passed:
        click.echo(f"deploy hil: FAILED (exit status {code}): {result.failure_message}",
                   err=True)
        sys.exit(code)


def _read_tuned(path: Path) -> tuple:
    """(controller, nominal, box, document) of a tuned config, hash checked.

    Its verification is checked by :func:`wmr_opt.deploy.codegen.check_exportable`.
    """
    from wmr_opt.control.tuned import load_tuned

    tuned = load_tuned(path, allow_unverified=True)
    return tuned.controller, tuned.nominal, tuned.uncertainty, tuned.document


@deploy_group.command("export")
@click.argument("tuned_file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder to write wmr_gains.h into.")
@click.option("--control-period", "control_period_s", type=float, default=None,
              help="Control period the firmware runs at [s] (default: the config's).")
@click.option("--measurement", default="ideal", show_default=True,
              help="Measurement model of the deployment; the verification must match it.")
@click.option("--torque-limit", "torque_limit_Nm", type=float, default=None,
              help="Per-wheel torque limit [N m] (default: the config's, else 8).")
@click.option("--slew", "slew_Nm_per_ms", type=float, default=1.0, show_default=True,
              help="Torque slew limit [N m per ms].")
def export_command(tuned_file: Path, out_dir: Path, control_period_s: float | None,
                   measurement: str, torque_limit_Nm: float | None,
                   slew_Nm_per_ms: float) -> None:
    """Write wmr_gains.h (fixed-point gains, limits, gain hash) from a verified TUNED_FILE."""
    from wmr_opt.commands.common import writable_dir
    from wmr_opt.config import write_text_atomic
    from wmr_opt.control.smc import CONTROLLER_PARAM_NAMES
    from wmr_opt.deploy.codegen import check_exportable, gain_header
    from wmr_opt.deploy.emulator import gain_set_hash

    with cli_errors():
        writable_dir(out_dir, "--out")
        controller, nominal, box, document = _read_tuned(tuned_file)
        period = controller.control_period_s if control_period_s is None else control_period_s
        check_exportable(document, str(tuned_file), period, measurement)
        values = controller.parameter_vector(nominal, box)
        limit = torque_limit_Nm or controller.wheel_torque_limit_Nm or 8.0
        text = gain_header(CONTROLLER_PARAM_NAMES, values, gain_hash=gain_set_hash(values),
                           control_period_s=period, torque_limit_Nm=limit,
                           slew_Nm_per_ms=slew_Nm_per_ms, source=tuned_file.name)
        out_dir.mkdir(parents=True, exist_ok=True)
        write_text_atomic(out_dir / "wmr_gains.h", text)
    click.echo(f"wrote {out_dir / 'wmr_gains.h'} (gain hash 0x{gain_set_hash(values):08X})")
