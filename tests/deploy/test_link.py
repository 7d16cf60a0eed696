"""The link against the emulator on a pty (the firmware's C in a child process)."""

from __future__ import annotations

import logging
import random
import time

import pytest

from wmr_opt.deploy import protocol as p
from wmr_opt.deploy.emulator import emulator_process
from wmr_opt.deploy.link import Link
from wmr_opt.errors import LinkError

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def emulator_port():
    with emulator_process() as path:
        yield path


@pytest.fixture
def link(emulator_port):
    with Link(emulator_port) as link:
        link.handshake()
        yield link
        link.request(p.EStop())
        link.request(p.ClearFault())


def _wait_for(predicate, what: str, limit_s: float = 5.0):
    """Poll ``predicate`` (which talks to the board) until it returns a truthy value."""
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
    raise AssertionError(f"timed out waiting for {what}")


def _cli(*args: str):
    from click.testing import CliRunner

    from wmr_opt.cli import cli

    return CliRunner().invoke(cli, list(args))


def test_handshake_reports_emulator_identity(link):
    assert link.hello.version == p.PROTOCOL_VERSION
    assert link.hello.flags & p.FLAG_ARMED == 0
    assert link.handshake_ok


def test_ping_json_shape(emulator_port):
    import json

    done = _cli("deploy", "ping", "--port", emulator_port, "--json")
    assert done.exit_code == 0, done.output
    out = json.loads(done.stdout)
    assert set(out) == {"protocol_version", "firmware_build", "gain_hash", "armed", "stats"}
    assert out["protocol_version"] == 1 and out["armed"] is False
    assert set(out["stats"]) == {"good", "bad", "dropped"} and out["stats"]["good"] >= 1


def test_missing_port_is_one_line_exit_2(tmp_path):
    missing = str(tmp_path / "ttyUSB9")
    done = _cli("deploy", "ping", "--port", missing)
    assert done.exit_code == 2
    assert done.stdout == ""
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and missing in lines[0] and "does not exist" in lines[0]


def test_busy_port_is_refused(link, emulator_port):
    with pytest.raises(LinkError, match=f"{emulator_port} is busy"):
        Link(emulator_port)


def test_arm_refused_on_gain_hash_mismatch(emulator_port):
    with Link(emulator_port, expected_gain_hash=0x12345678) as link:
        link.handshake()
        assert not link.handshake_ok
        with pytest.raises(LinkError, match="gain hash"):
            link.arm()
        assert link.request(p.StatusRequest()).flags & p.FLAG_ARMED == 0


def test_arm_refused_on_protocol_version_mismatch(link):
    link.hello = p.HelloReply(2, link.hello.build_id, link.hello.gain_hash, 0)
    with pytest.raises(LinkError, match="protocol version 2"):
        link.arm()
    assert link.request(p.StatusRequest()).flags & p.FLAG_ARMED == 0


def test_arm_before_handshake_refused(emulator_port):
    with Link(emulator_port) as fresh, pytest.raises(LinkError, match="before a HELLO"):
        fresh.arm()


def test_torque_round_trip_and_watchdog_trip(link):
    link.arm()
    status = link.torque(0.5, -0.5)
    assert status is not None and status.flags & p.FLAG_ARMED
    assert (status.tau1_q, status.tau2_q) == (512, -512)
    last_clock = status.clock_ms
    tripped = _wait_for(lambda: (s := link.request(p.StatusRequest())) and
                        s.flags & p.FLAG_TRIPPED and s, "the watchdog trip")
    assert (tripped.tau1_q, tripped.tau2_q) == (0, 0)
    # the emulated robot turned on the spot under (+0.5, -0.5) N m for the 100 ms
    assert tripped.enc1 > 10 and tripped.enc2 < -10
    assert tripped.clock_ms - last_clock >= p.WATCHDOG_MS
    after = link.torque(0.5, 0.5)
    assert after.flags == p.FLAG_TRIPPED and (after.tau1_q, after.tau2_q) == (0, 0)


def test_ack_requests_and_rtt_stats(link):
    link.param_set(p.PARAM_TORQUE_LIMIT, 4096)
    assert link.request(p.ParamGet(p.PARAM_TORQUE_LIMIT)) == p.ParamValue(
        p.PARAM_TORQUE_LIMIT, 4096)
    with pytest.raises(LinkError, match="refused PARAM_SET"):
        link.param_set(p.PARAM_WATCHDOG, 10)
    assert link.stats.rtt_percentile_ms(50) > 0.0
    assert link.stats.lost == 0


def test_random_bytes_counted_never_armed_hello_answered(link):
    before = link.request(p.StatsRequest())
    rng = random.Random(20)
    noise = bytes(rng.getrandbits(8) for _ in range(20_000))
    link._write(noise + b"\x00")
    expected = len([c for c in noise.split(b"\x00") if c])
    stats = link.request(p.StatsRequest(), 10.0)  # queued behind 1.7 s of paced noise
    rejected = sum(getattr(stats, k) - getattr(before, k)
                   for k in ("bad_crc", "bad_length", "dropped"))
    assert rejected == expected
    assert stats.good - before.good == 1  # the STATS request itself
    hello = link.handshake()
    assert hello.flags & p.FLAG_ARMED == 0


def test_baud_mismatch_counts_bad_frames_warns_never_arms(emulator_port, caplog):
    caplog.set_level(logging.WARNING, logger="wmr_opt.deploy.link")
    with Link(emulator_port) as right:
        before = right.request(p.StatsRequest())
    with Link(emulator_port, baud=9600) as wrong:
        with pytest.raises(LinkError, match="no HELLO reply"):
            wrong.handshake()
        with pytest.raises(LinkError, match="before a HELLO"):
            wrong.arm()
    assert any("baud rate (9600)" in r.getMessage() for r in caplog.records)
    with Link(emulator_port) as right:
        after = right.request(p.StatsRequest(), 1.0)
        assert after.bad_crc + after.bad_length > before.bad_crc + before.bad_length
        assert after.good == before.good + 1
        assert right.request(p.StatusRequest()).flags & p.FLAG_ARMED == 0


def test_reconnect_comes_back_disarmed(tmp_path):
    port = tmp_path / "ttyWMR"
    link = None
    try:
        with emulator_process() as first:
            port.symlink_to(first)
            link = Link(str(port))
            link.handshake()
            link.arm()
            assert link.torque(0.1, 0.1).flags & p.FLAG_ARMED
        with pytest.raises(LinkError, match="failed"):
            for _ in range(10):
                link.torque(0.1, 0.1)
        with emulator_process() as second:
            port.unlink()
            port.symlink_to(second)
            hello = link.reconnect()
            assert hello.flags & p.FLAG_ARMED == 0
            assert link.request(p.StatusRequest()).flags & p.FLAG_ARMED == 0
    finally:
        if link is not None:
            link.close()


def test_ack_retried_three_times_at_50ms_then_one_clear_error(tmp_path):
    import os
    import tty

    from wmr_opt.deploy.framing import FrameDecoder

    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        with Link(os.ttyname(slave)) as silent:
            silent.hello = p.HelloReply(p.PROTOCOL_VERSION, 0, 0, 0)
            silent.handshake_ok = True
            start = time.perf_counter()
            with pytest.raises(LinkError, match="no ACK to Arm after 4 attempts of 50 ms"):
                silent.arm()
            elapsed = time.perf_counter() - start
        os.set_blocking(master, False)
        frames = list(FrameDecoder().feed(os.read(master, 4096)))
        assert [f.msg_type for f in frames] == [p.ARM] * 4
        assert len({f.seq for f in frames}) == 4
        assert elapsed >= 4 * p.ACK_TIMEOUT_S
    finally:
        os.close(master)
        os.close(slave)


def test_cli_emulate_prints_the_device_path_first():
    import subprocess
    import sys

    child = subprocess.Popen([sys.executable, "-m", "wmr_opt", "deploy", "emulate", "--baud",
                              "115200"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                             text=True)
    try:
        import select

        ready, _, _ = select.select([child.stdout], [], [], 30.0)
        path = child.stdout.readline().strip() if ready else ""
        assert path.startswith("/dev/")
        with Link(path) as link:
            assert link.handshake().flags == 0
    finally:
        child.terminate()
        try:
            child.wait(timeout=5)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
        child.stdout.close()
