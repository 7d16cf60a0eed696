"""wmr-link v1 framing and messages: unit and property tests (hypothesis)."""

from __future__ import annotations

import struct

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wmr_opt.deploy import framing
from wmr_opt.deploy import protocol as p

ALL_MESSAGES = sorted({*p.REQUESTS.values(), *p.REPLIES.values()}, key=lambda c: c.__name__)
_RANGES = {"B": (0, 0xFF), "h": (-32768, 32767), "i": (-(2**31), 2**31 - 1),
           "I": (0, 2**32 - 1)}


def message_strategy(cls: type[p.Message]) -> st.SearchStrategy:
    codes = cls.FORMAT.lstrip("<")
    return st.tuples(*(st.integers(*_RANGES[c]) for c in codes)).map(lambda v: cls(*v))


any_message = st.one_of(*(message_strategy(c) for c in ALL_MESSAGES))
frames = st.tuples(st.integers(0, 255), st.integers(0, 255),
                   st.binary(max_size=framing.MAX_PAYLOAD_BYTES))


def test_crc_check_value():
    assert framing.crc16_ccitt_false(b"123456789") == 0x29B1
    assert framing.crc16_ccitt_false(b"") == 0xFFFF


@pytest.mark.parametrize("data", [b"", b"\x00", b"\x00\x00", b"\x00" * 300, b"\xff" * 600,
                                  b"\x01" * 253, b"\x01" * 254, b"\x01" * 255,
                                  b"\x01" * 254 + b"\x00", b"\x00" + b"\x02" * 508])
def test_cobs_edge_cases(data):
    encoded = framing.cobs_encode(data)
    assert 0 not in encoded
    assert len(encoded) <= len(data) + 1 + len(data) // 254
    assert framing.cobs_decode(encoded) == data


@given(st.binary(max_size=1200))
def test_cobs_round_trip(data):
    encoded = framing.cobs_encode(data)
    assert 0 not in encoded
    assert framing.cobs_decode(encoded) == data


@pytest.mark.parametrize("bad", [b"\x00", b"\x05\x01", b"\x02\x00", b"\x03\x01\x00"])
def test_cobs_decode_rejects(bad):
    with pytest.raises(ValueError, match="COBS"):
        framing.cobs_decode(bad)


@given(any_message, st.integers(0, 255))
def test_every_message_round_trips(message, seq):
    wire = message.encode(seq)
    assert len(wire) <= framing.MAX_FRAME_BYTES
    assert wire.count(0) == 1 and wire[-1] == 0
    decoder = p.MessageDecoder(reply=message.REPLY)
    assert list(decoder.feed(wire)) == [(seq, message)]
    assert decoder.counters == framing.FrameCounters(good=1)


@given(st.lists(frames, max_size=8), st.data())
def test_split_and_concatenated_frames_decode_in_order(sent, data):
    stream = b"".join(framing.encode_frame(*f) for f in sent)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=10)))
    decoder = framing.FrameDecoder()
    got = []
    for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True):
        got += [(f.seq, f.msg_type, f.payload) for f in decoder.feed(stream[a:b])]
    assert got == sent
    assert decoder.counters.bad == 0


def _is_subsequence(got: list, sent: list) -> bool:
    it = iter(sent)
    return all(any(g == s for s in it) for g in got)


@settings(derandomize=True, max_examples=300, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(frames, min_size=1, max_size=6), st.data())
def test_corruption_truncation_never_accepts_a_wrong_frame(sent, data):
    stream = bytearray(b"".join(framing.encode_frame(*f) for f in sent))
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(stream) - 1))
        action = data.draw(st.sampled_from(["flip", "delete", "insert"]))
        if action == "flip":
            stream[i] ^= data.draw(st.integers(1, 255))
        elif action == "delete":
            del stream[i]
        else:
            stream.insert(i, data.draw(st.integers(0, 255)))
        if not stream:
            break
    decoder = framing.FrameDecoder()
    got = [(f.seq, f.msg_type, f.payload) for f in decoder.feed(bytes(stream))]
    assert _is_subsequence(got, sent)


@given(st.binary(max_size=400), frames)
def test_resynchronises_after_noise(noise, frame):
    decoder = framing.FrameDecoder()
    list(decoder.feed(noise + b"\x00"))
    got = [(f.seq, f.msg_type, f.payload) for f in decoder.feed(framing.encode_frame(*frame))]
    assert got == [frame]


def test_overlong_frame_is_counted_and_discarded():
    decoder = framing.FrameDecoder()
    assert list(decoder.feed(b"\x01" * 200 + b"\x00")) == []
    assert decoder.counters.bad_length == 1
    ok = framing.encode_frame(1, p.HELLO)
    assert len(list(decoder.feed(ok))) == 1


def test_bad_crc_and_short_frames_are_counted():
    decoder = framing.FrameDecoder()
    wire = bytearray(framing.encode_frame(3, p.TORQUE_CMD, b"\x01\x02\x03\x04"))
    wire[3] ^= 0x40
    assert list(decoder.feed(bytes(wire))) == []
    assert list(decoder.feed(framing.cobs_encode(b"\x01\x02\x03") + b"\x00")) == []
    assert list(decoder.feed(b"\x00\x00")) == []  # empty frames are ignored, not counted
    assert (decoder.counters.bad_crc, decoder.counters.bad_length) == (1, 1)


def test_payload_too_long_is_refused():
    with pytest.raises(ValueError, match="at most 58"):
        framing.encode_frame(0, 0x20, bytes(59))


def test_message_decoder_drops_unknown_type_and_wrong_length():
    decoder = p.MessageDecoder(reply=False)
    wire = framing.encode_frame(1, 0x55) + framing.encode_frame(2, p.TORQUE_CMD, b"\x01")
    assert list(decoder.feed(wire)) == []
    assert (decoder.counters.good, decoder.counters.dropped) == (2, 2)


def test_status_layout_is_the_documented_one():
    status = p.Status(p.FLAG_ARMED, 512, -512, 1000, -1000, 123456)
    assert status.payload() == struct.pack("<BhhiiI", 1, 512, -512, 1000, -1000, 123456)
    assert len(status.payload()) == 17
    assert p.torque_to_q(0.5) == 512 and p.q_to_torque(-512) == -0.5
    assert p.torque_to_q(100.0) == 32767
