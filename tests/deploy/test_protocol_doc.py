"""docs/protocol.md: the worked frames are the ones the code builds."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from wmr_opt.deploy import framing
from wmr_opt.deploy import protocol as p

DOC = Path(__file__).resolve().parents[2] / "docs" / "protocol.md"
EXAMPLES = [(0x01, p.HelloRequest()), (0x2A, p.TorqueCmd(1536, -256)),
            (0x2A, p.Status(p.FLAG_ARMED, 1536, -256, 1000, -1000, 123456))]


def _examples() -> list[tuple[str, str, str]]:
    text = DOC.read_text()
    found = re.findall(r"Body `([0-9a-f ]+)`,\s+CRC\s+`0x([0-9A-F]{4})`\.\s+wire: ([0-9a-f ]+)",
                       text)
    return found


def test_doc_has_three_worked_frames():
    assert len(_examples()) == 3


@pytest.mark.parametrize("index", range(3))
def test_worked_frame_matches_code(index):
    body_hex, crc_hex, wire_hex = _examples()[index]
    seq, message = EXAMPLES[index]
    body = bytes((seq, message.TYPE)) + message.payload()
    assert bytes.fromhex(body_hex) == body
    assert int(crc_hex, 16) == framing.crc16_ccitt_false(body)
    assert bytes.fromhex(wire_hex.strip()) == message.encode(seq)


def test_documented_type_numbers_match_code():
    text = DOC.read_text()
    for name in ("HELLO", "STATUS", "TORQUE_CMD", "ARM", "DISARM", "ESTOP", "CLEAR_FAULT",
                 "PARAM_SET", "PARAM_GET", "STATS", "ACK", "FAULT"):
        assert f"| 0x{getattr(p, name):02X} | {name} |" in text, name
