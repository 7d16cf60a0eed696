"""A stand-in for the board on a pseudo-terminal: the firmware's own C code in the loop.

The emulator owns the master end of an ``os.openpty()`` pair; a client opens the slave
(``/dev/pts/N``) as it would a USB-serial port. Received bytes reach the firmware (the
host build of ``firmware/*.c``, see :mod:`wmr_opt.deploy.host_firmware`) only after their
wire time at the configured baud rate, and replies leave after theirs (a pty has no baud
limit of its own). Every board millisecond the plant (:class:`EncoderPlant`) is stepped with
the applied torques and the firmware polled, so its watchdog runs on the emulated clock.

Run it with ``wmr-opt deploy emulate`` or ``python -m wmr_opt.deploy.emulator``; it prints
the device path on its first line and runs until interrupted. :func:`emulator_process`
starts one in a child process for tests and ``deploy hil``.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import ctypes
import logging
import os
import select
import signal
import subprocess
import sys
import tempfile
import termios
import time
import tty
import zlib
from collections.abc import Iterator
from pathlib import Path

from wmr_opt.deploy.host_firmware import HostFirmware
from wmr_opt.deploy.plant import EncoderPlant
from wmr_opt.deploy.protocol import q_to_torque
from wmr_opt.errors import LinkError
from wmr_opt.model.params import RobotParams

logger = logging.getLogger(__name__)

#: Build id the emulated firmware reports ("EMU1").
EMULATOR_BUILD_ID = 0x31554D45
#: Default baud rate [bit/s].
DEFAULT_BAUD = 115200
#: The emulator polls instead of sleeping this long before a paced byte is due [s].
SPIN_S = 0.0002


#: termios speed constants → baud rate [bit/s].
_SPEEDS = {getattr(termios, f"B{b}"): b for b in (1200, 2400, 4800, 9600, 19200, 38400,
                                                  57600, 115200, 230400, 460800, 921600)
           if hasattr(termios, f"B{b}")}
#: Scramble of the bytes that survive a faster sender (see :func:`mismatched_line`).
_GARBLE = bytes((b * 167 + 71) & 0xFF for b in range(256))


def mismatched_line(data: bytes, sender_baud: int, receiver_baud: int) -> bytes:
    """What a UART at ``receiver_baud`` makes of ``data`` sent at ``sender_baud``.

    A crude model of a baud mismatch: each bit of a slower sender is sampled as a whole
    byte, 0x00 (a 0 bit, framing error) or 0xFF (a 1 bit), after a 0x00 for its start bit;
    of a faster sender only one byte in every ``ratio`` survives, scrambled.
    """
    if sender_baud == receiver_baud:
        return data
    if sender_baud < receiver_baud:
        out = bytearray()
        for byte in data:
            out.append(0)
            out += bytes(0xFF if (byte >> i) & 1 else 0x00 for i in range(8))
        return bytes(out)
    ratio = max(1, round(sender_baud / receiver_baud))
    return data[::ratio].translate(_GARBLE)


def wire_time_s(n_bytes: int, baud: int) -> float:
    """Time ``n_bytes`` take on an 8N1 line (10 bit times per byte) [s]."""
    return 10.0 * n_bytes / baud


class _PacedLine:
    """One direction of a serial line: chunks become available after their wire time."""

    def __init__(self, baud: int) -> None:
        self.baud = baud
        self.free_at = 0.0
        self.queue: collections.deque[tuple[float, bytes]] = collections.deque()

    def push(self, data: bytes, now: float) -> None:
        self.free_at = max(now, self.free_at) + wire_time_s(len(data), self.baud)
        self.queue.append((self.free_at, data))

    def due(self, now: float) -> bytes:
        out = bytearray()
        while self.queue and self.queue[0][0] <= now:
            out += self.queue.popleft()[1]
        return bytes(out)

    def next_time(self) -> float | None:
        return self.queue[0][0] if self.queue else None


def _tight_timer_slack() -> None:
    """Ask Linux for 1 us timer slack (default 50 us) so timed wake-ups are punctual."""
    try:
        libc = ctypes.CDLL(None)
        libc.prctl(29, 1000, 0, 0, 0)  # PR_SET_TIMERSLACK, in ns
    except (OSError, AttributeError):
        logger.debug("timer slack unchanged")


class Emulator:
    """The board: firmware, plant and paced line on the master end of a pty.

    Parameters
    ----------
    plant : EncoderPlant
        The robot the encoders read.
    baud : int
        Baud rate whose wire time is emulated [bit/s]; 0 disables pacing.
    gain_hash : int
        Gain-set hash the firmware reports in HELLO.
    lockstep_ms : int
        0 (default): the board's clock follows the wall clock. Otherwise simulated time:
        the clock advances this many milliseconds after each frame received (one control
        period per torque command), so a host that stalls never trips the watchdog and a
        run is reproducible; the wire's timing is then not modelled [ms].
    """

    def __init__(self, plant: EncoderPlant, baud: int = DEFAULT_BAUD, gain_hash: int = 0,
                 lockstep_ms: int = 0) -> None:
        self.plant = plant
        self.lockstep_ms = int(lockstep_ms)
        if self.lockstep_ms:
            baud = 0  # simulated time: the wire's timing is not modelled
        self.baud = baud
        self.firmware = HostFirmware(EMULATOR_BUILD_ID, gain_hash, clock_ms=0)
        self.firmware_gain_hash = gain_hash
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave, termios.TCSANOW)
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self.slave)
        self.running = True
        self._rx = _PacedLine(baud) if baud else None
        self._tx = _PacedLine(baud) if baud else None

    def close(self) -> None:
        """Close both ends of the pty."""
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)

    def client_baud(self) -> int | None:
        """The baud rate the client set on the slave end (None when unknown) [bit/s]."""
        try:
            return _SPEEDS.get(termios.tcgetattr(self.slave)[5])
        except termios.error:
            return None

    def _line(self, data: bytes, to_board: bool) -> bytes:
        """``data`` as it crosses the line: garbled when the two ends' baud rates differ."""
        client = self.client_baud()
        if not self.baud or client is None or client == self.baud:
            return data
        if to_board:
            return mismatched_line(data, client, self.baud)
        return mismatched_line(data, self.baud, client)

    def _send(self, data: bytes, now: float) -> None:
        if not data:
            return
        data = self._line(data, to_board=False)
        if self._tx is None:
            self._write(data)
        else:
            self._tx.push(data, now)

    def _write(self, data: bytes) -> None:
        """Put bytes on the line; a client that does not read loses them (an overrun)."""
        try:
            os.write(self.master, data)
        except BlockingIOError:
            logger.debug("client is not reading: %d reply bytes lost", len(data))

    def _advance_clock(self, clock_ms: int, now: float) -> None:
        fw = self.firmware
        while fw.clock_ms < clock_ms:
            tau1, tau2 = fw.pwm()
            self.plant.step(q_to_torque(tau1), q_to_torque(tau2))
            fw.set_encoders(*self.plant.encoder_counts())
            fw.set_clock(fw.clock_ms + 1)
            self._send(fw.poll(), now)

    def _wait_s(self, now: float, start: float) -> float:
        """How long the loop may block [s].

        Until the next ms tick, or until shortly before the next paced byte is due: the last
        :data:`SPIN_S` are polled, for a wire-time precision better than a timed wake-up
        gives on a loaded machine.
        """
        wait = start + (self.firmware.clock_ms + 1) / 1000.0 - now
        for line in (self._rx, self._tx):
            due = line.next_time() if line is not None else None
            if due is not None:
                wait = min(wait, due - now - SPIN_S)
        return max(0.0, wait)

    def _run_lockstep(self) -> None:
        """Serve in simulated time: each frame is answered, then the clock advances."""
        while self.running:
            readable, _, _ = select.select([self.master], [], [], 0.05)
            if not readable:
                continue
            try:
                data = os.read(self.master, 4096)
            except (BlockingIOError, InterruptedError):
                continue
            while data:
                end = data.find(b"\x00")
                chunk, data = (data, b"") if end < 0 else (data[:end + 1], data[end + 1:])
                self._send(self.firmware.receive(chunk), 0.0)
                if end >= 0:
                    self._advance_clock(self.firmware.clock_ms + self.lockstep_ms, 0.0)

    def run(self) -> None:
        """Serve until :attr:`running` is cleared (by a signal handler or another thread)."""
        if self.lockstep_ms:
            self._run_lockstep()
            return
        _tight_timer_slack()
        start = time.monotonic()
        while self.running:
            now = time.monotonic()
            readable, _, _ = select.select([self.master], [], [], self._wait_s(now, start))
            now = time.monotonic()
            if readable:
                try:
                    data = self._line(os.read(self.master, 4096), to_board=True)
                except (BlockingIOError, InterruptedError):
                    data = b""
                if self._rx is None:
                    self._advance_clock(int((now - start) * 1000.0), now)
                    self._send(self.firmware.receive(data), now)
                elif data:
                    self._rx.push(data, now)
            self._advance_clock(int((now - start) * 1000.0), now)
            if self._rx is not None:
                data = self._rx.due(now)
                if data:
                    self._send(self.firmware.receive(data), now)
            if self._tx is not None:
                data = self._tx.due(time.monotonic())
                if data:
                    self._write(data)


def gain_set_hash(parameters: object) -> int:
    """The u32 gain-set hash of a controller parameter vector (CRC-32 of float64 LE)."""
    import numpy as np

    return zlib.crc32(np.asarray(parameters, dtype="<f8").tobytes()) & 0xFFFFFFFF


def tuned_gain_hash(controller_path: str | Path) -> int:
    """The gain-set hash of a tuned config (what its ``deploy export`` header holds).

    Raises
    ------
    ConfigError
        When the file is not a tuned config or its content hash does not match.
    """
    from wmr_opt.control.tuned import load_tuned

    tuned = load_tuned(controller_path, allow_unverified=True)
    return gain_set_hash(tuned.controller.parameter_vector(tuned.nominal, tuned.uncertainty))


def build_emulator(scenario_path: str | Path | None = None, baud: int = DEFAULT_BAUD,
                   gain_hash: int | None = None, lockstep_ms: int = 0,
                   controller_path: str | Path | None = None) -> Emulator:
    """An emulator for a scenario's robot (initial state, constant disturbance, gains).

    Without a scenario the default :class:`RobotParams` start at rest at the origin and the
    gain hash is 0. ``controller_path`` (a tuned config) makes the board serve that
    config's gain hash, as a board flashed with its header does; ``gain_hash`` overrides
    both.
    """
    if gain_hash is None and controller_path is not None:
        gain_hash = tuned_gain_hash(controller_path)
    if scenario_path is None:
        return Emulator(EncoderPlant(RobotParams()), baud, gain_hash or 0, lockstep_ms)
    from wmr_opt.sim.scenario import load_scenario

    scenario = load_scenario(scenario_path)
    plant = EncoderPlant(scenario.robot, scenario.initial_state, scenario.disturbance.constant_Nm)
    if gain_hash is None:
        gain_hash = gain_set_hash(scenario.controller_parameters())
    return Emulator(plant, baud, gain_hash, lockstep_ms)


def serve(scenario_path: str | Path | None = None, baud: int = DEFAULT_BAUD,
          gain_hash: int | None = None, lockstep_ms: int = 0,
          controller_path: str | Path | None = None) -> None:
    """Start an emulator, print its device path on the first line, run until interrupted."""
    emulator = build_emulator(scenario_path, baud, gain_hash, lockstep_ms, controller_path)
    source = ("the controller's" if controller_path is not None and gain_hash is None else
              "the scenario's" if scenario_path is not None and gain_hash is None else
              "as given" if gain_hash is not None else
              "no gain set: start it with --scenario or --controller to serve one")
    print(f"emulated board serves gain hash 0x{emulator.firmware_gain_hash:08X} ({source})",
          file=sys.stderr, flush=True)

    def stop(signum: int, frame: object) -> None:
        del signum, frame  # a signal handler's arguments
        emulator.running = False

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    print(emulator.path, flush=True)
    try:
        emulator.run()
    finally:
        emulator.close()


@contextlib.contextmanager
def emulator_process(scenario_path: str | Path | None = None, baud: int = DEFAULT_BAUD,
                     timeout_s: float = 30.0, gain_hash: int | None = None,
                     lockstep_ms: int = 0, controller_path: str | Path | None = None
                     ) -> Iterator[str]:
    """Run an emulator in a child process; yields its device path, always stops it.

    The arguments are those of :func:`build_emulator`.

    Raises
    ------
    LinkError
        When the child does not print a device path within ``timeout_s``.
    """
    cmd = [sys.executable, "-m", "wmr_opt.deploy.emulator", "--baud", str(baud)]
    if scenario_path is not None:
        cmd += ["--scenario", str(scenario_path)]
    if gain_hash is not None:
        cmd += ["--gain-hash", str(gain_hash)]
    if lockstep_ms:
        cmd += ["--lockstep-ms", str(int(lockstep_ms))]
    if controller_path is not None:
        cmd += ["--controller", str(controller_path)]
    errors = tempfile.TemporaryFile()  # a file, not a pipe: a chatty child never blocks
    child = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=errors, text=True)
    try:
        ready, _, _ = select.select([child.stdout], [], [], timeout_s)
        line = child.stdout.readline().strip() if ready else ""
        if not line.startswith("/dev/"):
            child.kill()
            child.wait()
            errors.seek(0)
            err = errors.read().decode(errors="replace")
            raise LinkError(f"emulator did not start (expected a device path on its first "
                            f"line, got {line!r}) {err.strip()[-300:]}")
        yield line
    finally:
        child.terminate()
        try:
            child.wait(timeout=5)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
        child.stdout.close()
        errors.close()


def main(argv: list[str] | None = None) -> None:
    """``python -m wmr_opt.deploy.emulator [--scenario S] [--controller T] [--baud N]``."""
    parser = argparse.ArgumentParser(prog="wmr_opt.deploy.emulator")
    parser.add_argument("--scenario", default=None)
    parser.add_argument("--baud", type=int, default=DEFAULT_BAUD)
    parser.add_argument("--gain-hash", type=int, default=None)
    parser.add_argument("--lockstep-ms", type=int, default=0)
    parser.add_argument("--controller", default=None)
    args = parser.parse_args(argv)
    serve(args.scenario, args.baud, args.gain_hash, args.lockstep_ms, args.controller)


if __name__ == "__main__":
    main()
