"""Hardware in the loop: the law on the PC at the control period, the board over the link.

Each control period the PC sends one TORQUE_CMD and reads its STATUS. The law for period
``k`` needs the state at the instant its command takes effect on the board, one period after
the encoders of the previous STATUS were read: :class:`EncoderOdometry` estimates the state
at that sample and predicts it one period ahead with the nominal model and the torques held
(a one-period delay compensation). Metrics are those of ``wmr-opt simulate``, computed on
the estimated pose (all a real robot without a camera knows), plus the link's statistics.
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


@dataclass
class HilResult:
    """Outcome of a HIL run.

    Attributes
    ----------
    metrics : dict of numpy.ndarray
        :data:`wmr_opt.sim.metrics.METRIC_NAMES`, each of shape ``(1,)``.
    link : dict
        ``rtt_p50_ms``, ``rtt_p99_ms``, ``bad_frames``, ``lost_frames``,
        ``watchdog_trips``.
    series : dict of numpy.ndarray
        Per-period ``t_s``, ``x_m``, ``y_m``, ``error_m``, ``tau1_Nm``, ``tau2_Nm``, ...
    elapsed_s : float
        Wall time of the run [s].
    """

    metrics: dict
    link: dict
    series: dict = field(repr=False)
    elapsed_s: float = 0.0


def check_period(scenario: Scenario, baud: int) -> float:
    """The control period, if the link can carry one cycle in it [s].

    Raises
    ------
    ConfigError
        When one TORQUE_CMD + STATUS at ``baud`` plus a 2 ms margin does not fit.
    """
    period = scenario.controller.control_period_s
    cycle = wire_time_s(len(p.TorqueCmd(0, 0).encode(0)) + len(p.Status(0, 0, 0, 0, 0, 0)
                                                               .encode(0)), baud)
    if period < cycle + PERIOD_MARGIN_S:
        raise ConfigError(f"controller.control_period_s: {period * 1e3:g} ms is too short "
                          f"for hardware in the loop at {baud} baud (one cycle takes "
                          f"{cycle * 1e3:.3f} ms on the wire; expected >= "
                          f"{(cycle + PERIOD_MARGIN_S) * 1e3:.1f} ms)")
    return period


def prepare_link(link: Link, scenario: Scenario) -> float:
    """Handshake, the scenario's torque limit (if it has one), ARM; the board's limit [N m].

    The board's own limit and slew stay in force otherwise: HIL never widens what the
    firmware was built or configured to allow.

    Parameters
    ----------
    link : Link
        The open link to the board.
    scenario : Scenario
        Its ``controller.wheel_torque_limit_Nm`` (0: keep the board's) [N m].

    Returns
    -------
    float
        The torque limit the board enforces [N m].
    """
    link.handshake()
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


def control_loop(link: Link, scenario: Scenario, period: float, limit_Nm: float,
          realtime: bool = True) -> tuple[dict, float, int]:
    """The control loop; returns the series, the divergence time and the trip count.

    Parameters
    ----------
    link : Link
        The armed link (:func:`prepare_link`).
    scenario : Scenario
        The law's gains and model, the reference and the run's duration.
    period : float
        Control period [s] (:func:`check_period`).
    limit_Nm : float
        The board's torque limit [N m].
    realtime : bool
        Commands leave at the control instants by the wall clock; otherwise (a lockstep
        emulator, simulated time) each waits for the previous reply and the intervals are
        the nominal period.

    Returns
    -------
    tuple
        (series dict of arrays, divergence time [s] or inf, watchdog trips).
    """
    law, _ = numpy_functions(scenario.controller.accel_estimate)
    n = int(round(scenario.simulation.duration_s / period))
    table, _ = reference_table(scenario.reference, np.arange(n) * period)
    cp = [float(x) for x in scenario.controller_parameters()]
    pl = [float(x) for x in scenario.nominal.as_vector()]
    odo = EncoderOdometry(scenario.nominal, scenario.initial_state, ENCODER_COUNTS_PER_REV)
    rows, trips, diverged_at = [], 0, math.inf
    q = list(odo.state)
    u_prev, last_sent, start = (0.0, 0.0), None, time.perf_counter()
    for k in range(n):
        out = [float(x) for x in law(q, table[k], cp, pl, [0.0, 0.0])]
        u1, u2, tau1, tau2, s1, s2, pn, sat = out[:8]
        arrived = out[9] if len(out) > 9 else 0.0
        err = math.hypot(q[0] - table[k][0], q[1] - table[k][4])
        if not (math.isfinite(err + u1 + u2) and err < scenario.simulation.error_bound_m):
            diverged_at = k * period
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
        if status is None:  # lost: carry the prediction on; the encoders catch up later
            q = odo.predict(period, u_cmd, start=q)
            continue
        if status.flags & p.FLAG_TRIPPED:
            trips += 1
            logger.warning("board watchdog tripped at t = %.3f s; stopping", k * period)
            break
        odo.update(status.enc1, status.enc2, sent - last_sent if last_sent else 0.0, u_prev)
        last_sent, u_prev = sent, u_cmd
        # the next command takes effect one send-to-arrival delay after its send time,
        # as this one did: predict over the time between the two sends
        q = odo.predict(start + (k + 1) * period - sent if realtime else period, u_cmd)
    names = ("t_s", "x_m", "y_m", "error_m", "tau1_Nm", "tau2_Nm", "s1", "s2",
             "p_norm_mps", "saturated", "arrived")
    data = np.array(rows, dtype=float).reshape(-1, len(names))
    return {name: data[:, j] for j, name in enumerate(names)}, diverged_at, trips


def run_hil_on_port(scenario: Scenario, port: str, baud: int = DEFAULT_BAUD,
                    realtime: bool = True) -> HilResult:
    """Run the scenario's closed loop through the board at ``port``; always disarms after.

    ``realtime=False`` drives a lockstep emulator in simulated time (see
    :class:`~wmr_opt.deploy.emulator.Emulator`).

    Raises
    ------
    ConfigError
        When the control period is too short for the link.
    LinkError
        When the port is missing or busy, the handshake does not match, or ARM fails.
    """
    period = check_period(scenario, baud)
    expected = gain_set_hash(scenario.controller_parameters())
    with Link(port, baud, expected_gain_hash=expected) as link:
        limit_Nm = prepare_link(link, scenario)
        started = time.perf_counter()
        try:
            series, diverged_at, trips = control_loop(link, scenario, period, limit_Nm, realtime)
        finally:
            try:
                link.disarm()
            except LinkError:
                logger.warning("could not DISARM at the end; the board's watchdog will")
        elapsed = time.perf_counter() - started
        summary = link.summary()
    metrics = series_metrics(series, period, scenario.simulation.rms_after_s, diverged_at)
    link_stats = {"rtt_p50_ms": summary["rtt_p50_ms"], "rtt_p99_ms": summary["rtt_p99_ms"],
                  "bad_frames": summary["bad"], "lost_frames": summary["lost"],
                  "watchdog_trips": trips}
    return HilResult(metrics, link_stats, series, elapsed)


def run_hil(scenario: Scenario, port: str | None = None, baud: int = DEFAULT_BAUD,
            scenario_path: str | None = None, lockstep: bool = False) -> HilResult:
    """HIL on ``port``, or on an emulator started for the run when ``port`` is None.

    ``lockstep`` (emulator only): simulated time, one control period per torque command
    on the board's clock, so the run is reproducible on a loaded machine.

    Raises
    ------
    ConfigError
        For ``lockstep`` with a port, or a control period that is not whole milliseconds.
    """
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
            return run_hil_on_port(scenario, emulated, baud, realtime=False)
    if port is not None:
        return run_hil_on_port(scenario, port, baud)
    check_period(scenario, baud)
    gain_hash = gain_set_hash(scenario.controller_parameters())
    with emulator_process(scenario_path, baud, gain_hash=gain_hash) as emulated:
        return run_hil_on_port(scenario, emulated, baud)
