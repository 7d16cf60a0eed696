"""Framing of wmr-link v1: COBS, CRC-16/CCITT-FALSE and the incremental frame decoder.

A frame on the wire is ``COBS(body) 0x00`` with ``body = seq:u8 | type:u8 | payload |
crc:u16le`` and the CRC taken over ``seq``, ``type`` and ``payload``. An encoded frame,
delimiter included, is at most :data:`MAX_FRAME_BYTES` long. The C firmware in
``wmr_opt/deploy/firmware`` implements the same rules; ``docs/protocol.md`` is the
specification both follow.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from dataclasses import dataclass

logger = logging.getLogger(__name__)

#: Frame delimiter (the one byte value COBS keeps out of a frame's body).
DELIMITER = b"\x00"
#: Largest encoded frame on the wire, the 0x00 delimiter included [bytes].
MAX_FRAME_BYTES = 64
#: Largest body (seq, type, payload, crc) that encodes within MAX_FRAME_BYTES [bytes].
MAX_BODY_BYTES = MAX_FRAME_BYTES - 2
#: Smallest body: seq, type and the CRC [bytes].
MIN_BODY_BYTES = 4
#: Largest payload [bytes].
MAX_PAYLOAD_BYTES = MAX_BODY_BYTES - MIN_BODY_BYTES


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc16_ccitt_false(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor.

    Parameters
    ----------
    data : bytes
        The bytes to check.
    crc : int
        Running value to continue from (the init value 0xFFFF by default).

    Returns
    -------
    int
        The 16-bit CRC (0x29B1 for ``b"123456789"``).
    """
    for byte in data:
        crc = ((crc << 8) & 0xFFFF) ^ _CRC_TABLE[((crc >> 8) ^ byte) & 0xFF]
    return crc


def cobs_encode(data: bytes) -> bytes:
    """Consistent Overhead Byte Stuffing of ``data`` (no delimiter appended).

    Parameters
    ----------
    data : bytes
        Any bytes, zeros included.

    Returns
    -------
    bytes
        The encoding: no zero bytes, ``len(data) + 1 + len(data) // 254`` bytes at most.
    """
    out = bytearray([0])
    code_at, code = 0, 1
    for byte in data:
        if byte == 0:
            out[code_at] = code
            code_at, code = len(out), 1
            out.append(0)
            continue
        out.append(byte)
        code += 1
        if code == 0xFF:
            out[code_at] = code
            code_at, code = len(out), 1
            out.append(0)
    out[code_at] = code
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Invert :func:`cobs_encode`.

    Parameters
    ----------
    data : bytes
        A COBS encoding without its delimiter.

    Returns
    -------
    bytes
        The original bytes.

    Raises
    ------
    ValueError
        If ``data`` contains a zero or a code byte points past its end.
    """
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        if code == 0:
            raise ValueError(f"COBS: zero byte at offset {i} inside a frame")
        end = i + code
        if end > n:
            raise ValueError(f"COBS: code {code} at offset {i} runs past the frame end ({n})")
        block = data[i + 1:end]
        if 0 in block:
            raise ValueError(f"COBS: zero byte inside the block at offset {i}")
        out += block
        i = end
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


def encode_frame(seq: int, msg_type: int, payload: bytes = b"") -> bytes:
    """The wire bytes of one frame: ``COBS(seq | type | payload | crc16le) 0x00``.

    Parameters
    ----------
    seq : int
        Sequence number, 0..255.
    msg_type : int
        Message type, 0..255.
    payload : bytes
        At most :data:`MAX_PAYLOAD_BYTES` bytes.

    Returns
    -------
    bytes
        The encoded frame with its delimiter.
    """
    if not 0 <= seq <= 0xFF or not 0 <= msg_type <= 0xFF:
        raise ValueError(f"frame: seq {seq} and type {msg_type} must be in 0..255")
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise ValueError(f"frame type 0x{msg_type:02X}: payload of {len(payload)} bytes, "
                         f"at most {MAX_PAYLOAD_BYTES} fit in a {MAX_FRAME_BYTES}-byte frame")
    head = bytes((seq, msg_type)) + bytes(payload)
    crc = crc16_ccitt_false(head)
    return cobs_encode(head + bytes((crc & 0xFF, crc >> 8))) + DELIMITER


@dataclass(frozen=True)
class Frame:
    """One accepted frame (CRC and length checked).

    Attributes
    ----------
    seq : int
        Sequence number (a reply echoes the request's).
    msg_type : int
        Message type number.
    payload : bytes
        The payload, without seq, type or CRC.
    """

    seq: int
    msg_type: int
    payload: bytes


@dataclass
class FrameCounters:
    """What a decoder accepted and rejected.

    Attributes
    ----------
    good : int
        Frames accepted (COBS, length and CRC valid).
    bad_crc : int
        Frames whose CRC did not match.
    bad_length : int
        Frames with a COBS error, a body shorter than 4 bytes, or longer than 64 bytes on
        the wire (the decoder discards the rest up to the next delimiter).
    dropped : int
        Accepted frames that were not acted on (unknown type, payload length wrong for
        the type); counted by the message layer.
    """

    good: int = 0
    bad_crc: int = 0
    bad_length: int = 0
    dropped: int = 0

    @property
    def bad(self) -> int:
        """``bad_crc + bad_length``."""
        return self.bad_crc + self.bad_length


class FrameDecoder:
    """Incremental decoder: feed bytes in any pieces, get the accepted frames.

    Noise is skipped up to the next delimiter (resynchronisation); a frame with a bad CRC
    or length is never returned, only counted in :attr:`counters`. Empty frames (two
    delimiters in a row, e.g. a leading 0x00 a sender uses to flush the line) are ignored.
    """

    def __init__(self) -> None:
        self.counters = FrameCounters()
        self._buffer = bytearray()
        self._overflow = False

    def feed(self, data: bytes) -> Iterator[Frame]:
        """Consume ``data`` and yield each frame it completes.

        Parameters
        ----------
        data : bytes
            The next bytes from the line, in any split.

        Yields
        ------
        Frame
            Each accepted frame, in order.
        """
        start = 0
        while True:
            end = data.find(DELIMITER, start)
            if end < 0:
                self._append(data[start:])
                return
            self._append(data[start:end])
            frame = self._finish()
            if frame is not None:
                yield frame
            start = end + 1

    def _append(self, chunk: bytes) -> None:
        if self._overflow or not chunk:
            return
        self._buffer += chunk
        if len(self._buffer) > MAX_FRAME_BYTES - 1:
            self._overflow = True
            self._buffer.clear()

    def _finish(self) -> Frame | None:
        encoded, overflow = bytes(self._buffer), self._overflow
        self._buffer.clear()
        self._overflow = False
        if overflow:
            self.counters.bad_length += 1
            return None
        if not encoded:
            return None
        try:
            body = cobs_decode(encoded)
        except ValueError:
            self.counters.bad_length += 1
            return None
        if len(body) < MIN_BODY_BYTES:
            self.counters.bad_length += 1
            return None
        crc = body[-2] | (body[-1] << 8)
        if crc16_ccitt_false(body[:-2]) != crc:
            self.counters.bad_crc += 1
            return None
        self.counters.good += 1
        return Frame(body[0], body[1], body[2:-2])
