"""The deployment check of ``wmr-opt run``: a lockstep HIL run with the link's full account.

:func:`lockstep_check` is :func:`wmr_opt.deploy.hil.run_hil` with ``lockstep=True`` (the
firmware's C code on a pty, its clock advancing one control period per torque command, so
the run is reproducible on a loaded machine), plus what the report's link table needs and
``run_hil`` does not return: frames sent and received on both ends, the board's CRC and
length errors (from its STATS reply), the round-trip times' median, p99 and maximum, and
whether the HELLO handshake matched the gain-set hash the board was built with.

After the run, once the board is disarmed, it sends it a few corrupted frames (alternately
a wrong CRC and a frame too short to hold one) so the check shows the firmware dropping and
counting them; disarmed, they can do nothing else, and sent after the run they do not
advance the lockstep clock (the plant creeps under a constant disturbance) before it.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wmr_opt.deploy import protocol as p
from wmr_opt.deploy.emulator import DEFAULT_BAUD, emulator_process, gain_set_hash
from wmr_opt.deploy.framing import cobs_encode, crc16_ccitt_false
from wmr_opt.deploy.hil import build_loop, check_period, control_loop, prepare_link
from wmr_opt.deploy.hil_metrics import series_metrics
from wmr_opt.deploy.link import Link
from wmr_opt.errors import ConfigError, LinkError
from wmr_opt.sim.scenario import Scenario

logger = logging.getLogger(__name__)


@dataclass
class HilCheck:
    """Outcome of :func:`lockstep_check`.

    Attributes
    ----------
    metrics : dict of numpy.ndarray
        :data:`wmr_opt.sim.metrics.METRIC_NAMES` of the HIL run, each of shape ``(1,)``.
    link : dict
        Counters and round-trip times (see :func:`lockstep_check`).
    series : dict of numpy.ndarray
        Per control period: ``t_s``, ``x_m``, ``y_m`` (the encoders' pose), ``error_m``,
        ``tau1_Nm``, ``tau2_Nm``, ...
    elapsed_s : float
        Wall time of the control loop [s] (simulated time on the board).
    failure : str or None
        Why the run stopped early (a key of :data:`wmr_opt.deploy.hil.FAILURES`), None
        when it ran to its end.
    stopped_at_s : float or None
        Run time it stopped at [s], None when it ran to its end.
    """

    metrics: dict[str, np.ndarray]
    link: dict[str, Any]
    series: dict[str, np.ndarray] = field(repr=False)
    elapsed_s: float = 0.0
    failure: str | None = None
    stopped_at_s: float | None = None


class _CheckLink(Link):
    """A :class:`Link` that can also put raw (corrupted) frames on the line."""

    def send_raw(self, data: bytes) -> None:
        """Write ``data`` as it is (no seq, no reply expected).

        Parameters
        ----------
        data : bytes
            Wire bytes, delimiter included.
        """
        self._write(data)


def corrupted_frames(count: int) -> list[bytes]:
    """``count`` frames the board must drop: alternately a bad CRC and a too-short body.

    Parameters
    ----------
    count : int
        Number of frames.

    Returns
    -------
    list of bytes
        Wire bytes, each ending in its 0x00 delimiter.
    """
    body = bytes((0xF0, p.StatusRequest.TYPE))
    bad_crc = crc16_ccitt_false(body) ^ 0x5A5A
    frames = [cobs_encode(body + bytes((bad_crc & 0xFF, bad_crc >> 8))) + b"\x00",
              cobs_encode(b"\x01") + b"\x00"]
    return [frames[i % 2] for i in range(count)]


def _board_stats(link: Link) -> p.Stats:
    reply = link.request(p.StatsRequest(), p.ACK_TIMEOUT_S * 4)
    if not isinstance(reply, p.Stats):
        raise LinkError(f"serial port {link.port}: no answer to STATS")
    return reply


def _link_account(link: _CheckLink, injected: int, board: p.Stats, trips: int,
                  board_hash: int) -> dict[str, Any]:
    """The link table's numbers, from both ends' counters."""
    rtt = np.asarray(link.stats.rtt_s, dtype=float) * 1e3
    pc = link.decoder.counters
    hello = link.hello
    return {
        "frames_sent": link.stats.requests + injected, "requests": link.stats.requests,
        "replies": link.stats.replies, "frames_received_good": pc.good,
        "pc_bad_crc": pc.bad_crc, "pc_bad_length": pc.bad_length, "lost": link.stats.lost,
        "stale": link.stats.stale, "corrupted_sent": injected,
        "board_frames_good": board.good, "board_bad_crc": board.bad_crc,
        "board_bad_length": board.bad_length, "board_dropped": board.dropped,
        "rtt_median_ms": float(np.median(rtt)) if rtt.size else None,
        "rtt_p99_ms": float(np.percentile(rtt, 99)) if rtt.size else None,
        "rtt_max_ms": float(rtt.max()) if rtt.size else None,
        "watchdog_trips": trips, "handshake_ok": bool(link.handshake_ok),
        "board_gain_hash": f"0x{(hello.gain_hash if hello else 0):08X}",
        "expected_gain_hash": f"0x{link.expected_gain_hash or 0:08X}",
        "flashed_gain_hash": f"0x{board_hash:08X}",
        "firmware_build": f"0x{(hello.build_id if hello else 0):08X}",
        "protocol_version": hello.version if hello else None,
    }


def lockstep_check(scenario: Scenario, scenario_path: str, board_gain_hash: int,
                   baud: int = DEFAULT_BAUD, corrupted: int = 2) -> HilCheck:
    """Run the scenario's closed loop through a lockstep emulator; always disarms after.

    Parameters
    ----------
    scenario : Scenario
        The loop the PC runs (controller, nominal model, reference, duration); its control
        period must be whole milliseconds and long enough for one cycle at ``baud``.
    scenario_path : str
        Scenario file whose robot, initial state and constant disturbance the emulated
        board drives.
    board_gain_hash : int
        The gain-set hash the board reports in HELLO (the ``WMR_GAIN_HASH`` of the header
        it was built with); the PC arms only if it equals the hash of the gains it runs.
    baud : int
        Baud rate of the link [bit/s] (lockstep does not model the wire's timing).
    corrupted : int
        Corrupted frames sent to the board once it is disarmed after the run.

    Returns
    -------
    HilCheck

    Raises
    ------
    ConfigError
        When the control period is not whole milliseconds or too short for the link.
    LinkError
        When the emulator does not start, or the handshake does not match the gains.
    """
    period = check_period(scenario, baud)
    period_ms = period * 1000.0
    if abs(period_ms - round(period_ms)) > 1e-9:
        raise ConfigError(f"controller.control_period_s: expected whole milliseconds for a "
                          f"lockstep emulator, got {period_ms:g} ms")
    expected = gain_set_hash(scenario.controller_parameters())
    plan = build_loop(scenario, period)  # before ARM: the watchdog runs from there
    with emulator_process(scenario_path, baud, gain_hash=board_gain_hash,
                          lockstep_ms=round(period_ms)) as port, \
            _CheckLink(port, baud, expected_gain_hash=expected) as link:
        limit_Nm = prepare_link(link, scenario, scenario_path)
        started = time.perf_counter()
        try:
            outcome = control_loop(link, scenario, plan, limit_Nm, realtime=False)
        finally:
            link.disarm()
        elapsed = time.perf_counter() - started
        for frame in corrupted_frames(corrupted):  # disarmed: after the run, not before it
            link.send_raw(frame)
        board = _board_stats(link)
        account = _link_account(link, corrupted, board, outcome.trips, board_gain_hash)
    metrics = series_metrics(outcome.series, period, scenario.simulation.rms_after_s,
                             outcome.diverged_at_s)
    logger.info("lockstep HIL: %d periods, link %s", len(outcome.series["t_s"]), account)
    return HilCheck(metrics, account, outcome.series, elapsed, outcome.failure,
                    outcome.stopped_at_s)
