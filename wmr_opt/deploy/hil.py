"""Hardware in the loop: the law on the PC at the control period, the board over the link.

Each control period the PC sends one TORQUE_CMD and reads its STATUS. The law for period
``k`` needs the state at the instant its command takes effect on the board, one period after
the encoders of the previous STATUS were read: :class:`EncoderOdometry` estimates the state
at that sample and predicts it one period ahead with the nominal model and the torques held
(a one-period delay compensation). Metrics are those of ``wmr-opt simulate``, computed on
the estimated pose (all a real robot without a camera knows), plus the link's statistics.

The law and the reference table are built before the board is armed (:func:`build_loop`),
so the first TORQUE_CMD follows ARM at once. A run fails (:attr:`HilResult.failure`) when
the board's watchdog trips, the run diverges, or more replies are lost than allowed
(:class:`LossLimit`); it then stops, and says when and why.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

from wmr_opt.deploy import protocol as p
from wmr_opt.deploy.emulator import DEFAULT_BAUD, emulator_process, gain_set_hash, wire_time_s
from wmr_opt.deploy.hil_metrics import series_metrics
from wmr_opt.deploy.link import Link
from wmr_opt.deploy.odometry import EncoderOdometry
from wmr_opt.deploy.plant import ENCODER_COUNTS_PER_REV
from wmr_opt.errors import ConfigError, LinkError
from wmr_opt.sim.batch import reference_table
from wmr_opt.sim.kernel import numpy_functions
from wmr_opt.sim.scenario import Scenario

logger = logging.getLogger(__name__)

#: Margin the control period must leave over the wire time of one cycle [s].
PERIOD_MARGIN_S = 0.002
#: Busy-wait this long before each period starts, for a punctual send [s].
_SPIN_S = 0.0005


#: Why a run failed (:attr:`HilResult.failure`), in words.
FAILURES = {
    "watchdog_tripped": "the board's watchdog tripped (no torque command reached it for "
                        f"{p.WATCHDOG_MS} ms: the PC stalled or the link stopped)",
    "diverged": "the run diverged (the tracking error left simulation.error_bound_m or "
                "stopped being finite)",
    "lost_replies": "more replies were lost than --max-lost allows",
}


@dataclass(frozen=True)
class LossLimit:
    """How many STATUS replies a run may lose: a count, or a share of its torque commands.

    Attributes
    ----------
    count : int or None
        Lost replies allowed (when ``percent`` is None).
    percent : float or None
        Lost replies allowed, as a percentage of the run's torque commands [%].
    """

    count: int | None = 0
    percent: float | None = None

    @classmethod
    def parse(cls, text: str) -> LossLimit:
        """``"N"`` (replies) or ``"P%"`` (of the torque commands), e.g. ``"0"``, ``"1%"``.

        Raises
        ------
        ConfigError
            Naming ``--max-lost`` and what was expected.
        """
        raw = str(text).strip()
        try:
            if raw.endswith("%"):
                value = float(raw[:-1])
                if math.isfinite(value) and 0.0 <= value <= 100.0:
                    return cls(count=None, percent=value)
            elif raw.isdigit():
                return cls(count=int(raw))
        except ValueError:
            pass
        raise ConfigError(f"--max-lost: expected a count of replies (e.g. 3) or a percentage "
                          f"of the torque commands (e.g. 1%), got {text!r}")

    def allowed(self, commands: int) -> int:
        """Lost replies allowed in a run of ``commands`` torque commands."""
        if self.percent is None:
            return int(self.count or 0)
        return int(math.floor(commands * self.percent / 100.0 + 1e-9))

    def __str__(self) -> str:
        return f"{self.percent:g} %" if self.percent is not None else str(self.count)


def default_loss_limit(lockstep: bool) -> LossLimit:
    """``--max-lost``'s default: none in lockstep (simulated time), 1 % in real time."""
    return LossLimit(count=0) if lockstep else LossLimit(count=None, percent=1.0)


@dataclass
class LoopPlan:
    """Everything the control loop computes before the board is armed.

    Attributes
    ----------
    law : callable
        The NumPy law (:func:`wmr_opt.sim.kernel.numpy_functions`).
    table : numpy.ndarray
        The reference at every control instant, shape ``(n, ...)``.
    controller_parameters, nominal_parameters : list of float
        The law's gain and model vectors.
    n_periods : int
        Control periods of the run.
    period_s : float
        Control period [s].
    """

    law: object
    table: np.ndarray
    controller_parameters: list[float]
    nominal_parameters: list[float]
    n_periods: int
    period_s: float


@dataclass
class LoopOutcome:
    """What :func:`control_loop` ran, and why it stopped.

    Attributes
    ----------
    series : dict of numpy.ndarray
        Per period ``t_s``, ``x_m``, ``y_m``, ``error_m``, ``tau1_Nm``, ``tau2_Nm``, ...
    diverged_at_s : float
        Time of the divergence [s], inf when the run did not diverge.
    trips : int
        Watchdog trips the board reported (0 or 1: the run stops at the first).
    commands : int
        Torque commands sent.
    lost : int
        Torque commands whose STATUS did not arrive in time.
    failure : str or None
        A key of :data:`FAILURES`, None when the run went to its end.
    stopped_at_s : float or None
        Run time of the period it stopped in [s], None when it went to its end.
    """

    series: dict[str, np.ndarray]
    diverged_at_s: float
    trips: int
    commands: int
    lost: int
    failure: str | None = None
    stopped_at_s: float | None = None


@dataclass
class HilResult:
    """Outcome of a HIL run.

    Attributes
    ----------
    metrics : dict of numpy.ndarray
        :data:`wmr_opt.sim.metrics.METRIC_NAMES`, each of shape ``(1,)``, over the periods
        that ran (all of them only when :attr:`passed`).
    link : dict
        ``rtt_p50_ms``, ``rtt_p99_ms``, ``bad_frames``, ``lost_frames``,
        ``watchdog_trips``, ``torque_commands``, ``max_lost``.
    series : dict of numpy.ndarray
        Per-period ``t_s``, ``x_m``, ``y_m``, ``error_m``, ``tau1_Nm``, ``tau2_Nm``, ...
    elapsed_s : float
        Wall time of the run [s].
    failure : str or None
        Why the run failed (a key of :data:`FAILURES`), None when it passed.
    failure_message : str or None
        The failure in one sentence: when the run stopped and why.
    stopped_at_s : float or None
        Run time it stopped at [s] (None when it ran to the end).
    duration_s : float
        The run's planned duration [s].
    """

    metrics: dict
    link: dict
    series: dict = field(repr=False)
    elapsed_s: float = 0.0
    failure: str | None = None
    failure_message: str | None = None
    stopped_at_s: float | None = None
    duration_s: float = 0.0

    @property
    def passed(self) -> bool:
        """True when the run went to its end: no trip, no divergence, losses allowed."""
        return self.failure is None


#: Baud rates a board's UART may run at, for the hint of :func:`check_period` [bit/s].
STANDARD_BAUDS = (115200, 230400, 460800, 921600)


def cycle_time_s(baud: int) -> float:
    """Wire time of one TORQUE_CMD and its STATUS at ``baud`` [s]."""
    return wire_time_s(len(p.TorqueCmd(0, 0).encode(0))
                       + len(p.Status(0, 0, 0, 0, 0, 0).encode(0)), baud)


def shortest_period_s(baud: int) -> float:
    """The shortest control period HIL runs at ``baud``: one cycle plus the margin [s]."""
    return cycle_time_s(baud) + PERIOD_MARGIN_S


def check_period(scenario: Scenario, baud: int, source: str | None = None) -> float:
    """The control period, if the link can carry one cycle in it [s].

    Parameters
    ----------
    scenario : Scenario
        Its ``controller.control_period_s`` [s].
    baud : int
        Baud rate of the link [bit/s].
    source : str, optional
        Where the period comes from (a tuned config's path), for the message.

    Raises
    ------
    ConfigError
        When one TORQUE_CMD + STATUS at ``baud`` plus a 2 ms margin does not fit; the
        message names the period, the shortest that fits, and what to do.
    """
    period = scenario.controller.control_period_s
    cycle = cycle_time_s(baud)
    if period >= cycle + PERIOD_MARGIN_S:
        return period
    where = f" (of {source})" if source else ""
    faster = [b for b in STANDARD_BAUDS if b > baud and period >= shortest_period_s(b)]
    todo = (f"; or --baud {faster[0]}, if the board's UART runs at it" if faster else
            f" (no baud rate up to {STANDARD_BAUDS[-1]} carries {period * 1e3:g} ms)")
    shortest_ms = math.ceil(shortest_period_s(baud) * 1e3)
    what = (f"use a controller tuned at a control period of at least {shortest_ms:g} ms "
            "(controller.control_period_s of the tune's scenario), or the HIL scenario "
            "'wmr-opt run' writes (OUT/deploy/hil_scenario.toml: the tuned gains at the "
            "link's period)" if source else
            f"give the scenario a controller.control_period_s of at least {shortest_ms:g} ms")
    raise ConfigError(f"controller.control_period_s: {period * 1e3:g} ms{where} is too short "
                      f"for hardware in the loop at {baud} baud (one cycle takes "
                      f"{cycle * 1e3:.3f} ms on the wire; expected >= "
                      f"{(cycle + PERIOD_MARGIN_S) * 1e3:.1f} ms): {what}{todo}")


def gain_hash_refusal(port: str, board_hash: int, expected: int,
                      scenario_path: str | None = None,
                      controller_path: str | None = None) -> str:
    """The refusal to arm a board whose gain hash is not the run's, with what to do.

    Parameters
    ----------
    port : str
        The serial port.
    board_hash, expected : int
        The hash the board reports in HELLO and the hash of the gains the PC runs.
    scenario_path, controller_path : str, optional
        The run's scenario and tuned controller config, for the commands to suggest.

    Returns
    -------
    str
        One line.
    """
    served = f"0x{board_hash:08X}"
    if board_hash == 0:
        served += " (what 'wmr-opt deploy emulate' serves without --scenario or --controller)"
    if controller_path is not None:
        ours = f"the controller's ({controller_path})"
        scen = f"--scenario {scenario_path} " if scenario_path else ""
        todo = (f"start the emulator with 'wmr-opt deploy emulate {scen}--controller "
                f"{controller_path}', or flash the wmr_gains.h of 'wmr-opt deploy export "
                f"{controller_path} --out DIR'")
    else:
        ours = f"the scenario's ({scenario_path})" if scenario_path else "the run's"
        todo = (f"start the emulator with 'wmr-opt deploy emulate --scenario "
                f"{scenario_path or 'SCENARIO.toml'}', or pass --controller with the tuned "
                f"config the board was flashed with")
    return (f"serial port {port}: refusing to arm: the board serves gain hash {served} but "
            f"{ours} is 0x{expected:08X}: {todo}")


def prepare_link(link: Link, scenario: Scenario, scenario_path: str | None = None,
                 controller_path: str | None = None) -> float:
    """Handshake, the scenario's torque limit (if it has one), ARM; the board's limit [N m].

    The board's own limit and slew stay in force otherwise: HIL never widens what the
    firmware was built or configured to allow. Call it once everything the loop needs is
    built (:func:`build_loop`): the board's watchdog runs from ARM.

    Parameters
    ----------
    link : Link
        The open link to the board.
    scenario : Scenario
        Its ``controller.wheel_torque_limit_Nm`` (0: keep the board's) [N m].
    scenario_path, controller_path : str, optional
        The run's files, named in a refusal to arm (:func:`gain_hash_refusal`).

    Returns
    -------
    float
        The torque limit the board enforces [N m].

    Raises
    ------
    LinkError
        When the board's gain hash is not the run's, or it does not answer or arm.
    """
    hello = link.handshake()
    expected = link.expected_gain_hash
    if expected is not None and hello.gain_hash != expected:
        raise LinkError(gain_hash_refusal(link.port, hello.gain_hash, expected,
                                          scenario_path, controller_path))
    limit = scenario.controller.wheel_torque_limit_Nm
    if limit > 0:
        link.param_set(p.PARAM_TORQUE_LIMIT, p.torque_to_q(limit))
    reply = link.request(p.ParamGet(p.PARAM_TORQUE_LIMIT), p.ACK_TIMEOUT_S * 4)
    if not isinstance(reply, p.ParamValue):
        raise LinkError(f"serial port {link.port}: no answer to PARAM_GET torque limit")
    link.arm()
    return p.q_to_torque(reply.value)


def _wait_until(deadline: float) -> None:
    remaining = deadline - time.perf_counter()
    if remaining > _SPIN_S:
        time.sleep(remaining - _SPIN_S)
    while time.perf_counter() < deadline:
        pass


def build_loop(scenario: Scenario, period: float) -> LoopPlan:
    """The law, the reference at every control instant and the parameter vectors.

    Built before ARM (it takes tens of milliseconds, more on a loaded machine, against
    the board's 100 ms watchdog).

    Parameters
    ----------
    scenario : Scenario
        The law's gains and model, the reference and the run's duration.
    period : float
        Control period [s] (:func:`check_period`).

    Returns
    -------
    LoopPlan
    """
    law, _ = numpy_functions(scenario.controller.accel_estimate)
    n = int(round(scenario.simulation.duration_s / period))
    table, _ = reference_table(scenario.reference, np.arange(n) * period)
    plan = LoopPlan(law, table, [float(x) for x in scenario.controller_parameters()],
                    [float(x) for x in scenario.nominal.as_vector()], n, period)
    logger.debug("built the law and the reference table (%d periods of %g ms)", n,
                 period * 1e3)
    return plan


#: Log the loop's progress every this many torque commands.
PROGRESS_EVERY = 100


def control_loop(link: Link, scenario: Scenario, plan: LoopPlan, limit_Nm: float,
                 realtime: bool = True, max_lost: int | None = None) -> LoopOutcome:
    """The control loop, until the run's end, a trip, a divergence or too many losses.

    Parameters
    ----------
    link : Link
        The armed link (:func:`prepare_link`).
    scenario : Scenario
        The nominal model, initial state and error bound of the run.
    plan : LoopPlan
        The law and the reference (:func:`build_loop`, built before ARM).
    limit_Nm : float
        The board's torque limit [N m].
    realtime : bool
        Commands leave at the control instants by the wall clock; otherwise (a lockstep
        emulator, simulated time) each waits for the previous reply and the intervals are
        the nominal period.
    max_lost : int or None
        Lost replies allowed; the run stops at the next one. None: no limit.

    Returns
    -------
    LoopOutcome
    """
    period, table, law = plan.period_s, plan.table, plan.law
    cp, pl = plan.controller_parameters, plan.nominal_parameters
    odo = EncoderOdometry(scenario.nominal, scenario.initial_state, ENCODER_COUNTS_PER_REV)
    rows, trips, lost, diverged_at = [], 0, 0, math.inf
    failure: str | None = None
    stopped_at: float | None = None
    q = list(odo.state)
    u_prev, last_sent, start = (0.0, 0.0), None, time.perf_counter()
    for k in range(plan.n_periods):
        out = [float(x) for x in law(q, table[k], cp, pl, [0.0, 0.0])]
        u1, u2, tau1, tau2, s1, s2, pn, sat = out[:8]
        arrived = out[9] if len(out) > 9 else 0.0
        err = math.hypot(q[0] - table[k][0], q[1] - table[k][4])
        if not (math.isfinite(err + u1 + u2) and err < scenario.simulation.error_bound_m):
            diverged_at = stopped_at = k * period
            failure = "diverged"
            break
        # what the board will apply once its slew settles: the command within its limit
        tau1, tau2 = (max(-limit_Nm, min(limit_Nm, tau)) for tau in (tau1, tau2))
        sat = float(sat or max(abs(tau1), abs(tau2)) >= limit_Nm)
        u_cmd = (tau1 + tau2, tau1 - tau2)
        if realtime:
            _wait_until(start + k * period)
            sent = time.perf_counter()
        else:
            sent = start + k * period  # simulated time
        status = link.torque(tau1, tau2, timeout_s=0.8 * period if realtime else 5.0)
        rows.append((k * period, q[0], q[1], err, tau1, tau2, s1, s2, pn, sat, arrived))
        if (k + 1) % PROGRESS_EVERY == 0:
            logger.info("t = %.3f s: %d torque commands sent, %d replies lost",
                        k * period, k + 1, lost + (status is None))
        if status is None:  # lost: carry the prediction on; the encoders catch up later
            lost += 1
            if max_lost is not None and lost > max_lost:
                failure, stopped_at = "lost_replies", k * period
                break
            q = odo.predict(period, u_cmd, start=q)
            continue
        if status.flags & p.FLAG_TRIPPED:
            trips += 1
            failure, stopped_at = "watchdog_tripped", k * period
            logger.info("board watchdog tripped at t = %.3f s; stopping", k * period)
            break
        odo.update(status.enc1, status.enc2, sent - last_sent if last_sent else 0.0, u_prev)
        last_sent, u_prev = sent, u_cmd
        # the next command takes effect one send-to-arrival delay after its send time,
        # as this one did: predict over the time between the two sends
        q = odo.predict(start + (k + 1) * period - sent if realtime else period, u_cmd)
    names = ("t_s", "x_m", "y_m", "error_m", "tau1_Nm", "tau2_Nm", "s1", "s2",
             "p_norm_mps", "saturated", "arrived")
    data = np.array(rows, dtype=float).reshape(-1, len(names))
    series = {name: data[:, j] for j, name in enumerate(names)}
    return LoopOutcome(series, diverged_at, trips, len(rows), lost, failure, stopped_at)


def failure_message(outcome: LoopOutcome, duration_s: float, max_lost: int | None,
                    loss_limit: LossLimit | None = None) -> str | None:
    """When and why a run stopped, in one sentence; None when it went to its end.

    Parameters
    ----------
    outcome : LoopOutcome
        The loop's outcome.
    duration_s : float
        The run's planned duration [s].
    max_lost : int or None
        Lost replies that were allowed.
    loss_limit : LossLimit, optional
        The ``--max-lost`` they came from, for the message.
    """
    if outcome.failure is None:
        return None
    why = FAILURES[outcome.failure]
    if outcome.failure == "lost_replies":
        given = f" ({loss_limit} of the run's commands)" if loss_limit is not None and \
            loss_limit.percent is not None else ""
        why = (f"{outcome.lost} replies were lost, more than --max-lost {max_lost}{given} "
               f"allows")
    return (f"the run stopped at t = {outcome.stopped_at_s:.3f} s of {duration_s:g} s: "
            f"{why}")


def run_hil_on_port(scenario: Scenario, port: str, baud: int = DEFAULT_BAUD,
                    realtime: bool = True, max_lost: LossLimit | None = None,
                    scenario_path: str | None = None,
                    controller_path: str | None = None) -> HilResult:
    """Run the scenario's closed loop through the board at ``port``; always disarms after.

    ``realtime=False`` drives a lockstep emulator in simulated time (see
    :class:`~wmr_opt.deploy.emulator.Emulator`). The law and the reference are built
    before the board is armed.

    Parameters
    ----------
    scenario : Scenario
        The run.
    port : str
        Serial device of the board.
    baud : int
        Baud rate [bit/s].
    realtime : bool
        Real time (wall clock) or lockstep (simulated time).
    max_lost : LossLimit, optional
        Lost replies allowed (default :func:`default_loss_limit`).
    scenario_path, controller_path : str, optional
        The run's files, named in messages.

    Returns
    -------
    HilResult
        With :attr:`HilResult.failure` set when the board tripped, the run diverged or
        replies were lost beyond ``max_lost``.

    Raises
    ------
    ConfigError
        When the control period is too short for the link.
    LinkError
        When the port is missing or busy, the handshake does not match, or ARM fails.
    """
    period = check_period(scenario, baud, controller_path)
    limit = max_lost if max_lost is not None else default_loss_limit(not realtime)
    expected = gain_set_hash(scenario.controller_parameters())
    plan = build_loop(scenario, period)
    allowed = limit.allowed(plan.n_periods)
    with Link(port, baud, expected_gain_hash=expected) as link:
        limit_Nm = prepare_link(link, scenario, scenario_path, controller_path)
        started = time.perf_counter()
        try:
            outcome = control_loop(link, scenario, plan, limit_Nm, realtime, allowed)
        finally:
            try:
                link.disarm()
            except LinkError:
                logger.warning("could not DISARM at the end; the board's watchdog will")
        elapsed = time.perf_counter() - started
        summary = link.summary()
    metrics = series_metrics(outcome.series, period, scenario.simulation.rms_after_s,
                             outcome.diverged_at_s)
    link_stats = {"rtt_p50_ms": summary["rtt_p50_ms"], "rtt_p99_ms": summary["rtt_p99_ms"],
                  "bad_frames": summary["bad"], "lost_frames": summary["lost"],
                  "watchdog_trips": outcome.trips, "torque_commands": outcome.commands,
                  "max_lost": allowed}
    duration = plan.n_periods * period
    return HilResult(metrics, link_stats, outcome.series, elapsed, outcome.failure,
                     failure_message(outcome, duration, allowed, limit), outcome.stopped_at_s,
                     duration)


def run_hil(scenario: Scenario, port: str | None = None, baud: int = DEFAULT_BAUD,
            scenario_path: str | None = None, lockstep: bool = False,
            max_lost: LossLimit | None = None, controller_path: str | None = None
            ) -> HilResult:
    """HIL on ``port``, or on an emulator started for the run when ``port`` is None.

    ``lockstep`` (emulator only): simulated time, one control period per torque command
    on the board's clock, so the run is reproducible on a loaded machine.

    Parameters
    ----------
    scenario : Scenario
        The run (with a tuned controller, if any, in place).
    port : str or None
        Serial device of the board; None starts an emulator for the run.
    baud : int
        Baud rate [bit/s].
    scenario_path : str, optional
        The scenario file (the emulator's robot, initial state and disturbance).
    lockstep : bool
        Simulated time (emulator only).
    max_lost : LossLimit, optional
        Lost replies allowed (default: 0 in lockstep, 1 % in real time).
    controller_path : str, optional
        The tuned config in the scenario, named in messages.

    Raises
    ------
    ConfigError
        For ``lockstep`` with a port, or a control period that is not whole milliseconds.
    """
    options = {"max_lost": max_lost, "scenario_path": scenario_path,
               "controller_path": controller_path}
    if lockstep:
        if port is not None:
            raise ConfigError("--lockstep drives the emulator this run starts; it cannot "
                              "be used with --port")
        period_ms = scenario.controller.control_period_s * 1000.0
        if abs(period_ms - round(period_ms)) > 1e-9 or round(period_ms) < 1:
            raise ConfigError(f"controller.control_period_s: expected whole milliseconds "
                              f"for a lockstep emulator, got {period_ms:g} ms")
        gain_hash = gain_set_hash(scenario.controller_parameters())
        with emulator_process(scenario_path, baud, gain_hash=gain_hash,
                              lockstep_ms=round(period_ms)) as emulated:
            return run_hil_on_port(scenario, emulated, baud, realtime=False, **options)
    if port is not None:
        return run_hil_on_port(scenario, port, baud, **options)
    check_period(scenario, baud, controller_path)
    gain_hash = gain_set_hash(scenario.controller_parameters())
    with emulator_process(scenario_path, baud, gain_hash=gain_hash) as emulated:
        return run_hil_on_port(scenario, emulated, baud, **options)
