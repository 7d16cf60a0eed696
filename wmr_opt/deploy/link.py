"""The PC end of wmr-link: pyserial, the incremental decoder, handshake, ARM and statistics.

:class:`Link` sends requests and matches replies by their echoed seq. Reading follows the
pyserial idiom ``read(in_waiting or 1)`` after waiting for readiness, so bytes are handed to
:class:`~wmr_opt.deploy.protocol.MessageDecoder` in whatever pieces they arrive.

Safety rules it enforces: ARM is refused unless a HELLO handshake succeeded with the
expected protocol version and gain-set hash; ARM and PARAM_SET wait for an ACK (50 ms,
retried 3 times); torque commands are never retransmitted; after the port disappears,
:meth:`Link.reconnect` reopens it with back-off and leaves the board disarmed — the PC
never re-arms by itself.
"""

from __future__ import annotations

import logging
import select
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np
import serial

from wmr_opt.deploy import protocol as p
from wmr_opt.errors import LinkError

logger = logging.getLogger(__name__)

#: Bad frames, or requests unanswered in a row, after which the link warns about a
#: probable baud-rate mismatch.
BAD_FRAME_WARNING = 8
UNANSWERED_WARNING = 4
#: Default wait for a reply to a request without ACK semantics [s].
REPLY_TIMEOUT_S = 0.050


@dataclass
class LinkStats:
    """Round-trip and loss statistics of a link.

    Attributes
    ----------
    requests : int
        Requests sent (retries included).
    replies : int
        Replies matched to a request.
    lost : int
        Requests that got no reply before their timeout.
    stale : int
        Valid replies that matched no outstanding request (late or duplicate).
    rtt_s : collections.deque
        The most recent round-trip times [s].
    """

    requests: int = 0
    replies: int = 0
    lost: int = 0
    stale: int = 0
    rtt_s: deque = field(default_factory=lambda: deque(maxlen=100_000))

    def rtt_percentile_ms(self, q: float) -> float | None:
        """Percentile ``q`` (0..100) of the round-trip time [ms]; None before any reply."""
        if not self.rtt_s:
            return None
        return float(np.percentile(np.asarray(self.rtt_s), q) * 1e3)


def open_port(port: str, baud: int) -> serial.Serial:
    """Open ``port`` exclusively, non-blocking, 8N1.

    Raises
    ------
    LinkError
        With one line naming the port when it does not exist, is busy or cannot be opened.
    """
    try:
        return serial.Serial(port, baud, timeout=0, write_timeout=1.0, exclusive=True)
    except serial.SerialException as err:
        text = str(err)
        if "exclusively lock" in text or "busy" in text.lower():
            reason = "is busy (another program has it open)"
        elif "No such file" in text or getattr(err, "errno", None) == 2:
            reason = "does not exist"
        else:
            reason = f"cannot be opened ({text})"
        raise LinkError(f"serial port {port} {reason}") from None
    except (OSError, ValueError) as err:
        raise LinkError(f"serial port {port} cannot be opened ({err})") from None


class Link:
    """A wmr-link connection to one board (or its emulator).

    Parameters
    ----------
    port : str
        Device path, e.g. ``/dev/ttyUSB0`` or an emulator's ``/dev/pts/N``.
    baud : int
        Baud rate [bit/s].
    expected_gain_hash : int or None
        Gain-set hash the board must report before ARM is allowed; None allows any (for
        ``ping`` and tests without a configuration).
    """

    def __init__(self, port: str, baud: int = 115200, expected_gain_hash: int | None = None
                 ) -> None:
        self.port = port
        self.baud = baud
        self.expected_gain_hash = expected_gain_hash
        self.stats = LinkStats()
        self.decoder = p.MessageDecoder(reply=True)
        self.hello: p.HelloReply | None = None
        self.handshake_ok = False
        self._seq = 0
        self._warned = False
        self._unanswered = 0
        self._serial: serial.Serial | None = open_port(port, baud)

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the port (the board's watchdog disarms it if it was armed)."""
        if self._serial is not None:
            try:
                self._serial.close()
            except (OSError, serial.SerialException):
                pass
            self._serial = None

    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFF
        return self._seq

    def _io_error(self, err: Exception) -> LinkError:
        self.close()
        self.handshake_ok = False
        return LinkError(f"serial port {self.port} failed: {err}")

    def _write(self, data: bytes) -> None:
        if self._serial is None:
            raise LinkError(f"serial port {self.port} is closed")
        try:
            self._serial.write(data)
        except (OSError, serial.SerialException) as err:
            raise self._io_error(err) from None

    def _read_some(self, timeout_s: float) -> bytes:
        ser = self._serial
        if ser is None:
            raise LinkError(f"serial port {self.port} is closed")
        try:
            if not ser.in_waiting:
                ready, _, _ = select.select([ser.fileno()], [], [], max(0.0, timeout_s))
                if not ready:
                    return b""
            return ser.read(ser.in_waiting or 1)
        except (OSError, serial.SerialException, TypeError) as err:
            raise self._io_error(err) from None

    def _check_line(self) -> None:
        bad = self.decoder.counters.bad
        if self._warned or (bad < BAD_FRAME_WARNING and self._unanswered < UNANSWERED_WARNING):
            return
        self._warned = True
        logger.warning("serial port %s: %d bad frames, %d requests unanswered in a row - is "
                       "the baud rate (%d) the board's?", self.port, bad, self._unanswered,
                       self.baud)

    def request(self, message: p.Message, timeout_s: float = REPLY_TIMEOUT_S
                ) -> p.Message | None:
        """Send ``message`` once and wait for the reply with its seq; None on timeout.

        Replies with another seq (late answers to earlier requests) are counted as stale.
        """
        seq = self._next_seq()
        sent = time.perf_counter()
        self._write(message.encode(seq))
        self.stats.requests += 1
        logger.debug("serial port %s: sent %s seq %d", self.port, type(message).__name__, seq)
        deadline = sent + timeout_s
        while True:
            data = self._read_some(deadline - time.perf_counter())
            for got_seq, reply in self.decoder.feed(data):
                if got_seq == seq:
                    self.stats.rtt_s.append(time.perf_counter() - sent)
                    self.stats.replies += 1
                    self._unanswered = 0
                    return reply
                self.stats.stale += 1
            if time.perf_counter() >= deadline:
                self.stats.lost += 1
                self._unanswered += 1
                self._check_line()
                return None
            if data:
                self._check_line()

    def _acked(self, message: p.Message) -> p.Message:
        """Send with ACK semantics: 50 ms timeout, 3 retries; the ACK or FAULT."""
        for attempt in range(1 + p.ACK_RETRIES):
            reply = self.request(message, p.ACK_TIMEOUT_S)
            if isinstance(reply, (p.Ack, p.Fault)):
                return reply
            logger.info("%s: no ACK (attempt %d)", type(message).__name__, attempt + 1)
        raise LinkError(f"serial port {self.port}: no ACK to {type(message).__name__} after "
                        f"{1 + p.ACK_RETRIES} attempts of {p.ACK_TIMEOUT_S * 1e3:.0f} ms")

    def handshake(self) -> p.HelloReply:
        """HELLO (3 retries): records the board's identity; ARM needs it to match.

        Raises
        ------
        LinkError
            When the board does not answer.
        """
        self.handshake_ok = False
        for _ in range(1 + p.ACK_RETRIES):
            reply = self.request(p.HelloRequest(), p.ACK_TIMEOUT_S)
            if isinstance(reply, p.HelloReply):
                break
        else:
            raise LinkError(f"serial port {self.port}: no HELLO reply after "
                            f"{1 + p.ACK_RETRIES} attempts (is a wmr-link board there, at "
                            f"{self.baud} baud?)")
        self.hello = reply
        self.handshake_ok = reply.version == p.PROTOCOL_VERSION and (
            self.expected_gain_hash is None or reply.gain_hash == self.expected_gain_hash)
        return reply

    def arm(self) -> None:
        """ARM the board, only after a matching handshake.

        Raises
        ------
        LinkError
            When the handshake is missing or did not match (protocol version, gain hash),
            or the board refuses or does not ACK.
        """
        hello = self.hello
        if hello is None:
            raise LinkError(f"serial port {self.port}: refusing to arm before a HELLO handshake")
        if hello.version != p.PROTOCOL_VERSION:
            raise LinkError(f"serial port {self.port}: refusing to arm: board speaks protocol "
                            f"version {hello.version}, expected {p.PROTOCOL_VERSION}: flash "
                            f"the firmware of this wmr-opt (wmr_opt/deploy/firmware) or use "
                            f"the wmr-opt release that speaks version {hello.version}")
        if self.expected_gain_hash is not None and hello.gain_hash != self.expected_gain_hash:
            raise LinkError(f"serial port {self.port}: refusing to arm: board gain hash "
                            f"0x{hello.gain_hash:08X}, the configuration's is "
                            f"0x{self.expected_gain_hash:08X}: start the emulator with "
                            f"--controller tuned.toml (or --scenario), or flash the "
                            f"wmr_gains.h of 'wmr-opt deploy export'")
        if not self.handshake_ok:
            raise LinkError(f"serial port {self.port}: refusing to arm without a valid "
                            "handshake")
        reply = self._acked(p.Arm())
        if isinstance(reply, p.Fault):
            raise LinkError(f"serial port {self.port}: board refused ARM (fault code "
                            f"{reply.code}: it is tripped or e-stopped, and a trip latches "
                            f"until CLEAR_FAULT or a reset: restart the emulator, or reset "
                            f"the board)")

    def param_set(self, param_id: int, value: int) -> None:
        """PARAM_SET with ACK (board must be disarmed).

        Raises
        ------
        LinkError
            On a FAULT reply or no ACK.
        """
        reply = self._acked(p.ParamSet(param_id, value))
        if isinstance(reply, p.Fault):
            raise LinkError(f"serial port {self.port}: board refused PARAM_SET id "
                            f"0x{param_id:02X} = {value} (fault code {reply.code})")

    def disarm(self) -> None:
        """DISARM with ACK (also after a trip or e-stop: harmless)."""
        self._acked(p.Disarm())

    def torque(self, tau1_Nm: float, tau2_Nm: float, timeout_s: float = REPLY_TIMEOUT_S
               ) -> p.Status | None:
        """One TORQUE_CMD (never retransmitted); its STATUS, or None when lost."""
        reply = self.request(p.TorqueCmd(p.torque_to_q(tau1_Nm), p.torque_to_q(tau2_Nm)),
                             timeout_s)
        return reply if isinstance(reply, p.Status) else None

    def reconnect(self, max_wait_s: float = 5.0, first_delay_s: float = 0.05) -> p.HelloReply:
        """Reopen the port with exponential back-off, handshake and make sure it is disarmed.

        Raises
        ------
        LinkError
            When the port has not come back within ``max_wait_s``.
        """
        self.close()
        deadline = time.monotonic() + max_wait_s
        delay = first_delay_s
        last: Exception | None = None
        while time.monotonic() < deadline:
            try:
                self._serial = open_port(self.port, self.baud)
                self.decoder = p.MessageDecoder(reply=True)
                hello = self.handshake()
                self.disarm()
                return hello
            except LinkError as err:
                last = err
                self.close()
            time.sleep(min(delay, max(0.0, deadline - time.monotonic())))
            delay = min(delay * 2.0, 1.0)
        raise LinkError(f"serial port {self.port} did not come back within {max_wait_s:g} s"
                        f" ({last})")

    def summary(self) -> dict[str, object]:
        """Counters and RTT percentiles as plain values (for JSON)."""
        c = self.decoder.counters
        return {"good": c.good, "bad": c.bad, "dropped": c.dropped + self.stats.lost,
                "requests": self.stats.requests, "lost": self.stats.lost,
                "stale": self.stats.stale, "rtt_p50_ms": self.stats.rtt_percentile_ms(50),
                "rtt_p99_ms": self.stats.rtt_percentile_ms(99)}
