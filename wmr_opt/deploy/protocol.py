"""wmr-link v1: the messages between the PC and the PIC, as dataclasses.

Framing (COBS, CRC-16/CCITT-FALSE, the incremental decoder) lives in
:mod:`wmr_opt.deploy.framing` and is re-exported here. Every field is fixed point and
little-endian. Torques are signed Q5.10 [N m] (1 LSB = 1/1024 N m); encoder counts are
int32; the board clock is a u32 in milliseconds. Wheel order is always right wheel
(``tau1``) then left wheel (``tau2``), the model's ``u = [tau1 + tau2, tau1 - tau2]``.
``docs/protocol.md`` is the specification; this module and the C firmware implement it.
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Iterator
from dataclasses import astuple, dataclass
from typing import ClassVar

from wmr_opt.deploy.framing import (
    MAX_FRAME_BYTES,
    MAX_PAYLOAD_BYTES,
    Frame,
    FrameCounters,
    FrameDecoder,
    cobs_decode,
    cobs_encode,
    crc16_ccitt_false,
    encode_frame,
)

logger = logging.getLogger(__name__)

__all__ = ["MAX_FRAME_BYTES", "MAX_PAYLOAD_BYTES", "Frame", "FrameCounters", "FrameDecoder",
           "cobs_decode", "cobs_encode", "crc16_ccitt_false", "encode_frame"]

#: Protocol version reported by HELLO.
PROTOCOL_VERSION = 1
#: Fractional bits of a torque field (Q5.10: 1 LSB = 1/1024 N m).
TORQUE_FRAC_BITS = 10
#: Watchdog: no valid TORQUE_CMD for this long while armed trips the board [ms].
WATCHDOG_MS = 100
#: ACK timeout of ARM and PARAM_SET [s] and the number of retries after the first try.
ACK_TIMEOUT_S = 0.050
ACK_RETRIES = 3

# Message type numbers (fixed so that other implementations interoperate).
HELLO, STATUS, ACK = 0x01, 0x02, 0x06
TORQUE_CMD, ARM, DISARM, ESTOP, CLEAR_FAULT = 0x10, 0x11, 0x12, 0x13, 0x14
PARAM_SET, PARAM_GET, STATS, FAULT = 0x20, 0x21, 0x30, 0x7F

# State flags (HELLO and STATUS).
FLAG_ARMED, FLAG_TRIPPED, FLAG_SATURATED, FLAG_ESTOP = 0x01, 0x02, 0x04, 0x08

# Parameter ids of PARAM_SET / PARAM_GET.
PARAM_TORQUE_LIMIT, PARAM_SLEW_LIMIT, PARAM_WATCHDOG = 0x01, 0x02, 0x03

# FAULT codes.
FAULT_BAD_STATE, FAULT_BAD_PARAM, FAULT_READ_ONLY = 0x01, 0x02, 0x03


def torque_to_q(torque_Nm: float) -> int:
    """A torque [N m] as a saturated Q5.10 int16."""
    value = round(torque_Nm * (1 << TORQUE_FRAC_BITS))
    return max(-32768, min(32767, value))


def q_to_torque(value: int) -> float:
    """A Q5.10 int16 as a torque [N m]."""
    return value / (1 << TORQUE_FRAC_BITS)


@dataclass(frozen=True)
class Message:
    """Base of every message: a type number and a little-endian struct layout.

    Subclasses set ``TYPE`` (the type number), ``FORMAT`` (the :mod:`struct` layout of the
    payload, fields in declaration order) and ``REPLY`` (True for board → PC messages).
    """

    TYPE: ClassVar[int] = -1
    FORMAT: ClassVar[str] = "<"
    REPLY: ClassVar[bool] = False

    def payload(self) -> bytes:
        """The payload bytes of this message."""
        return struct.pack(self.FORMAT, *astuple(self))

    def encode(self, seq: int) -> bytes:
        """The wire bytes of this message in a frame with sequence number ``seq``."""
        return encode_frame(seq, self.TYPE, self.payload())

    @classmethod
    def from_payload(cls, payload: bytes) -> Message:
        """Parse ``payload``; ValueError when its length is wrong for the type."""
        size = struct.calcsize(cls.FORMAT)
        if len(payload) != size:
            raise ValueError(f"{cls.__name__} (type 0x{cls.TYPE:02X}): payload of "
                             f"{len(payload)} bytes, expected {size}")
        return cls(*struct.unpack(cls.FORMAT, payload))


@dataclass(frozen=True)
class HelloRequest(Message):
    """HELLO request (PC → board, empty payload)."""

    TYPE: ClassVar[int] = HELLO


@dataclass(frozen=True)
class HelloReply(Message):
    """HELLO reply.

    Attributes
    ----------
    version : int
        Protocol version (u8).
    build_id : int
        Firmware build id (u32).
    gain_hash : int
        Hash of the gain set compiled into the firmware (u32).
    flags : int
        State flags (u8, ``FLAG_*``).
    """

    TYPE: ClassVar[int] = HELLO
    FORMAT: ClassVar[str] = "<BIIB"
    REPLY: ClassVar[bool] = True
    version: int
    build_id: int
    gain_hash: int
    flags: int


@dataclass(frozen=True)
class StatusRequest(Message):
    """STATUS request (PC → board, empty payload): a STATUS without a torque command."""

    TYPE: ClassVar[int] = STATUS


@dataclass(frozen=True)
class Status(Message):
    """STATUS reply, the answer to every TORQUE_CMD.

    Attributes
    ----------
    flags : int
        State flags (u8): armed, watchdog tripped, saturated, e-stop.
    tau1_q, tau2_q : int
        Applied torques, right and left wheel (int16 Q5.10 [N m]).
    enc1, enc2 : int
        Encoder counts, right and left wheel (int32).
    clock_ms : int
        Board clock (u32) [ms].
    """

    TYPE: ClassVar[int] = STATUS
    FORMAT: ClassVar[str] = "<BhhiiI"
    REPLY: ClassVar[bool] = True
    flags: int
    tau1_q: int
    tau2_q: int
    enc1: int
    enc2: int
    clock_ms: int


@dataclass(frozen=True)
class TorqueCmd(Message):
    """TORQUE_CMD: the wheel torques to apply (never retransmitted).

    Attributes
    ----------
    tau1_q, tau2_q : int
        Right and left wheel torque (int16 Q5.10 [N m]).
    """

    TYPE: ClassVar[int] = TORQUE_CMD
    FORMAT: ClassVar[str] = "<hh"
    tau1_q: int
    tau2_q: int


@dataclass(frozen=True)
class Arm(Message):
    """ARM (empty): disarmed → armed; answered by ACK, or FAULT in any other state."""

    TYPE: ClassVar[int] = ARM


@dataclass(frozen=True)
class Disarm(Message):
    """DISARM (empty): motors to zero, armed → disarmed; always ACKed."""

    TYPE: ClassVar[int] = DISARM


@dataclass(frozen=True)
class EStop(Message):
    """ESTOP (empty): motors to zero, latched until power cycle or CLEAR_FAULT."""

    TYPE: ClassVar[int] = ESTOP


@dataclass(frozen=True)
class ClearFault(Message):
    """CLEAR_FAULT (empty): tripped or e-stop → disarmed; FAULT when armed."""

    TYPE: ClassVar[int] = CLEAR_FAULT


@dataclass(frozen=True)
class ParamSet(Message):
    """PARAM_SET, accepted only while disarmed; answered by ACK or FAULT.

    Attributes
    ----------
    param_id : int
        ``PARAM_*`` (u8).
    value : int
        New value (int32, the parameter's own fixed-point unit).
    """

    TYPE: ClassVar[int] = PARAM_SET
    FORMAT: ClassVar[str] = "<Bi"
    param_id: int
    value: int


@dataclass(frozen=True)
class ParamGet(Message):
    """PARAM_GET request.

    Attributes
    ----------
    param_id : int
        ``PARAM_*`` (u8).
    """

    TYPE: ClassVar[int] = PARAM_GET
    FORMAT: ClassVar[str] = "<B"
    param_id: int


@dataclass(frozen=True)
class ParamValue(Message):
    """PARAM_GET reply.

    Attributes
    ----------
    param_id : int
        ``PARAM_*`` (u8).
    value : int
        Present value (int32).
    """

    TYPE: ClassVar[int] = PARAM_GET
    FORMAT: ClassVar[str] = "<Bi"
    REPLY: ClassVar[bool] = True
    param_id: int
    value: int


@dataclass(frozen=True)
class StatsRequest(Message):
    """STATS request (empty)."""

    TYPE: ClassVar[int] = STATS


@dataclass(frozen=True)
class Stats(Message):
    """STATS reply: the board's receive counters.

    Attributes
    ----------
    good, bad_crc, bad_length, dropped : int
        Counters (u32), as in :class:`~wmr_opt.deploy.framing.FrameCounters`.
    """

    TYPE: ClassVar[int] = STATS
    FORMAT: ClassVar[str] = "<IIII"
    REPLY: ClassVar[bool] = True
    good: int
    bad_crc: int
    bad_length: int
    dropped: int


@dataclass(frozen=True)
class Ack(Message):
    """ACK.

    Attributes
    ----------
    acked_type : int
        The type of the request acknowledged (u8).
    """

    TYPE: ClassVar[int] = ACK
    FORMAT: ClassVar[str] = "<B"
    REPLY: ClassVar[bool] = True
    acked_type: int


@dataclass(frozen=True)
class Fault(Message):
    """FAULT: a request refused.

    Attributes
    ----------
    code : int
        ``FAULT_*`` (u8).
    request_type : int
        The type of the refused request (u8).
    """

    TYPE: ClassVar[int] = FAULT
    FORMAT: ClassVar[str] = "<BB"
    REPLY: ClassVar[bool] = True
    code: int
    request_type: int


REQUESTS: dict[int, type[Message]] = {c.TYPE: c for c in (
    HelloRequest, StatusRequest, TorqueCmd, Arm, Disarm, EStop, ClearFault, ParamSet,
    ParamGet, StatsRequest)}
REPLIES: dict[int, type[Message]] = {c.TYPE: c for c in (
    HelloReply, Status, ParamValue, Stats, Ack, Fault)}


def decode_message(frame: Frame, *, reply: bool) -> Message:
    """The message in an accepted frame.

    Parameters
    ----------
    frame : Frame
        A frame from :class:`FrameDecoder`.
    reply : bool
        True on the PC side (the frame is a board → PC reply), False on the board side.

    Raises
    ------
    ValueError
        For an unknown type or a payload whose length is wrong for the type.
    """
    table = REPLIES if reply else REQUESTS
    cls = table.get(frame.msg_type)
    if cls is None:
        raise ValueError(f"frame seq {frame.seq}: unknown {'reply' if reply else 'request'} "
                         f"type 0x{frame.msg_type:02X}")
    return cls.from_payload(frame.payload)


class MessageDecoder:
    """Incremental decoder of messages: frames, then messages; counts what it drops.

    Parameters
    ----------
    reply : bool
        True to decode board → PC replies (the PC side), False for requests.
    """

    def __init__(self, reply: bool = True) -> None:
        self.reply = reply
        self.frames = FrameDecoder()

    @property
    def counters(self) -> FrameCounters:
        """The frame counters: good, bad_crc, bad_length, dropped."""
        return self.frames.counters

    def feed(self, data: bytes) -> Iterator[tuple[int, Message]]:
        """Consume ``data``; yield ``(seq, message)`` for each valid message it completes."""
        for frame in self.frames.feed(data):
            try:
                message = decode_message(frame, reply=self.reply)
            except ValueError as err:
                self.frames.counters.dropped += 1
                logger.debug("dropped: %s", err)
                continue
            yield frame.seq, message
