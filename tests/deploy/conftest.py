"""Fixtures of the deploy tests: a fresh host-built firmware, frame helpers."""

from __future__ import annotations

import shutil

import pytest

from wmr_opt.deploy import protocol as p
from wmr_opt.deploy.host_firmware import HostFirmware


class Board:
    """A host firmware with a reply decoder: send a message, get the replies."""

    def __init__(self, fw: HostFirmware) -> None:
        self.fw = fw
        self.decoder = p.MessageDecoder(reply=True)
        self.seq = 0

    def send(self, message: p.Message) -> list[tuple[int, p.Message]]:
        self.seq = (self.seq + 1) & 0xFF
        return list(self.decoder.feed(self.fw.receive(message.encode(self.seq))))

    def one(self, message: p.Message) -> p.Message:
        replies = self.send(message)
        assert len(replies) == 1, replies
        seq, reply = replies[0]
        assert seq == self.seq
        return reply

    def advance_to(self, clock_ms: int) -> None:
        """Advance the board clock one ms at a time, polling at each (as the main loop)."""
        for t in range(self.fw.clock_ms + 1, clock_ms + 1):
            self.fw.set_clock(t)
            self.fw.poll()


@pytest.fixture
def board() -> Board:
    if shutil.which("gcc") is None and shutil.which("cc") is None:
        pytest.fail("the firmware tests need gcc (apt-get install gcc; .ci/run does)")
    return Board(HostFirmware(build_id=0x0B, gain_hash=0xC0FFEE, clock_ms=1000))
