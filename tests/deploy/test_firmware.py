"""The firmware's C code, built for the host and driven through ctypes."""

from __future__ import annotations

import random
import re
import shutil
import subprocess

import crc
import pytest
from cobs import cobs
from hypothesis import given, settings
from hypothesis import strategies as st

from wmr_opt.deploy import framing
from wmr_opt.deploy import protocol as p
from wmr_opt.deploy.host_firmware import FIRMWARE_DIR, FIRMWARE_SOURCES, HostFirmware

CCITT_FALSE = crc.Calculator(crc.Crc16.IBM_3740)


@pytest.mark.parametrize("source", [*FIRMWARE_SOURCES, "host_hal.c"])
def test_compiles_with_strict_flags(source, tmp_path):
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.fail("the firmware tests need gcc (apt-get install gcc; .ci/run does)")
    cmd = [gcc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-c",
           str(FIRMWARE_DIR / source), "-o", str(tmp_path / "x.o")]
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_firmware_has_no_float_or_malloc():
    for name in (*FIRMWARE_SOURCES, "wmr_fw.h", "frame.h", "cobs.h", "crc16.h", "hal.h"):
        code = re.sub(r"/\*.*?\*/", "", (FIRMWARE_DIR / name).read_text(), flags=re.S)
        for word in ("float", "double", "malloc", "free(", "stdlib.h"):
            assert word not in code, f"{name} uses {word}"


def test_hello_reports_identity_and_starts_disarmed(board):
    reply = board.one(p.HelloRequest())
    assert reply == p.HelloReply(p.PROTOCOL_VERSION, 0x0B, 0xC0FFEE, 0)
    assert board.fw.state == "disarmed"


def test_torque_ignored_while_disarmed(board):
    status = board.one(p.TorqueCmd(1000, 1000))
    assert isinstance(status, p.Status)
    assert (status.flags, status.tau1_q, status.tau2_q) == (0, 0, 0)
    assert board.fw.pwm() == (0, 0)


def test_arm_command_clamp_and_slew(board):
    assert board.one(p.ParamSet(p.PARAM_TORQUE_LIMIT, 2048)) == p.Ack(p.PARAM_SET)
    assert board.one(p.ParamSet(p.PARAM_SLEW_LIMIT, 100)) == p.Ack(p.PARAM_SET)
    assert board.one(p.Arm()) == p.Ack(p.ARM)
    board.advance_to(1010)
    status = board.one(p.TorqueCmd(5000, -300))
    # clamped to 2048, then slewed at 100 per ms (the main loop polled every ms)
    assert (status.tau1_q, status.tau2_q) == (100, -100)
    assert status.flags == p.FLAG_ARMED | p.FLAG_SATURATED
    assert status.clock_ms == 1010
    board.advance_to(1030)
    assert board.fw.pwm() == (2048, -300)
    status = board.one(p.TorqueCmd(2000, -300))
    assert (status.tau1_q, status.tau2_q, status.flags) == (2000, -300, p.FLAG_ARMED)


def test_watchdog_trips_within_100ms_and_stays_latched(board):
    board.one(p.Arm())
    board.advance_to(1040)
    board.one(p.TorqueCmd(500, 500))
    last_cmd = board.fw.clock_ms
    while board.fw.state == "armed":
        assert board.fw.pwm() != (0, 0)
        board.advance_to(board.fw.clock_ms + 1)
        assert board.fw.clock_ms < last_cmd + 200, "watchdog never tripped"
    trip_after = board.fw.clock_ms - last_cmd
    assert 90 <= trip_after <= 110
    assert trip_after == p.WATCHDOG_MS
    assert board.fw.state == "tripped" and board.fw.pwm() == (0, 0)
    status = board.one(p.TorqueCmd(500, 500))
    assert status.flags == p.FLAG_TRIPPED and (status.tau1_q, status.tau2_q) == (0, 0)
    assert board.fw.pwm() == (0, 0)
    assert board.one(p.Arm()) == p.Fault(p.FAULT_BAD_STATE, p.ARM)
    assert board.one(p.ClearFault()) == p.Ack(p.CLEAR_FAULT)
    assert board.fw.state == "disarmed"


def test_watchdog_trips_without_any_command_after_arm(board):
    board.one(p.Arm())
    board.advance_to(1000 + p.WATCHDOG_MS - 1)
    assert board.fw.state == "armed"
    board.advance_to(1000 + p.WATCHDOG_MS)
    assert board.fw.state == "tripped"


def test_estop_latched_until_clear_fault_while_disarmed(board):
    board.one(p.Arm())
    board.one(p.TorqueCmd(800, 800))
    assert board.one(p.EStop()) == p.Ack(p.ESTOP)
    assert board.fw.pwm() == (0, 0) and board.fw.state == "estop"
    assert board.one(p.Disarm()) == p.Ack(p.DISARM)
    assert board.fw.state == "estop"
    assert board.one(p.Arm()) == p.Fault(p.FAULT_BAD_STATE, p.ARM)
    assert board.one(p.HelloRequest()).flags == p.FLAG_ESTOP
    assert board.one(p.ClearFault()) == p.Ack(p.CLEAR_FAULT)
    assert board.one(p.Arm()) == p.Ack(p.ARM)
    assert board.one(p.ClearFault()) == p.Fault(p.FAULT_BAD_STATE, p.CLEAR_FAULT)


def test_params_refused_while_armed_or_out_of_range(board):
    assert board.one(p.ParamSet(p.PARAM_TORQUE_LIMIT, 0)) == p.Fault(p.FAULT_BAD_PARAM,
                                                                     p.PARAM_SET)
    assert board.one(p.ParamSet(p.PARAM_WATCHDOG, 50)) == p.Fault(p.FAULT_READ_ONLY,
                                                                 p.PARAM_SET)
    assert board.one(p.ParamGet(p.PARAM_WATCHDOG)) == p.ParamValue(p.PARAM_WATCHDOG, 100)
    board.one(p.Arm())
    assert board.one(p.ParamSet(p.PARAM_SLEW_LIMIT, 5)) == p.Fault(p.FAULT_BAD_STATE,
                                                                  p.PARAM_SET)


def test_random_bytes_counted_never_armed_hello_still_answered(board):
    rng = random.Random(11)
    noise = bytes(rng.getrandbits(8) for _ in range(20_000))
    replies = list(board.decoder.feed(board.fw.receive(noise)))
    counters = board.fw.counters()
    frames_seen = len([c for c in noise.split(b"\x00")[:-1] if c])
    assert counters["bad_crc"] + counters["bad_length"] + counters["dropped"] \
        + counters["good"] == frames_seen
    assert counters["good"] == 0 and replies == []
    assert board.fw.state == "disarmed"
    board.fw.receive(b"\x00")  # end the trailing partial noise frame
    assert board.one(p.HelloRequest()).version == p.PROTOCOL_VERSION


def test_frames_from_independent_cobs_and_crc_packages(board):
    def independent_frame(seq: int, msg_type: int, payload: bytes = b"") -> bytes:
        head = bytes((seq, msg_type)) + payload
        return cobs.encode(head + CCITT_FALSE.checksum(head).to_bytes(2, "little")) + b"\x00"

    def verify(wire: bytes) -> tuple[int, int, bytes]:
        assert wire.endswith(b"\x00") and wire.count(0) == 1
        body = cobs.decode(wire[:-1])
        assert CCITT_FALSE.checksum(body[:-2]) == int.from_bytes(body[-2:], "little")
        return body[0], body[1], body[2:-2]

    seq, msg_type, payload = verify(board.fw.receive(independent_frame(9, p.HELLO)))
    assert (seq, msg_type) == (9, p.HELLO)
    assert p.HelloReply.from_payload(payload).gain_hash == 0xC0FFEE
    assert verify(board.fw.receive(independent_frame(10, p.ARM)))[1:] == (p.ACK, bytes([p.ARM]))
    cmd = (700).to_bytes(2, "little", signed=True) + (-700).to_bytes(2, "little", signed=True)
    seq, msg_type, payload = verify(board.fw.receive(independent_frame(11, p.TORQUE_CMD, cmd)))
    status = p.Status.from_payload(payload)
    assert (seq, msg_type, status.tau1_q, status.tau2_q) == (11, p.STATUS, 700, -700)


@settings(max_examples=60, deadline=None)
@given(st.binary(max_size=600))
def test_c_and_python_decoders_count_alike(noise):
    fw = HostFirmware()
    fw.receive(noise + b"\x00")
    python = framing.FrameDecoder()
    list(python.feed(noise + b"\x00"))
    c = fw.counters()
    assert (c["bad_crc"], c["bad_length"], c["good"]) == (
        python.counters.bad_crc, python.counters.bad_length, python.counters.good)
