"""The firmware's own C code built for the host and driven through ctypes.

:func:`build_host_library` compiles ``firmware/*.c`` (the portable firmware plus
``host_hal.c``) with the strict flags of :data:`CFLAGS` into a cached shared library;
:class:`HostFirmware` wraps it. The host hal's millisecond clock is set by the caller, so a
test advances board time exactly and waits on state, never on the wall clock.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import tempfile
from functools import cache
from pathlib import Path

from wmr_opt.cbuild import cache_dir, find_compiler
from wmr_opt.errors import LinkError

#: The firmware directory (sources shipped with the package).
FIRMWARE_DIR = Path(__file__).resolve().parent / "firmware"
#: Portable firmware sources (what a board port compiles, with its own hal).
FIRMWARE_SOURCES = ("crc16.c", "cobs.c", "frame.c", "wmr_fw.c")
#: Strict C99 flags the firmware must compile cleanly with.
STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")
#: Flags of the host build.
CFLAGS = (*STRICT_FLAGS, "-O2", "-fPIC", "-shared")

_STATE_NAMES = ("disarmed", "armed", "tripped", "estop")


def _sources() -> list[Path]:
    return [FIRMWARE_DIR / name for name in (*FIRMWARE_SOURCES, "host_hal.c")]


@cache
def build_host_library() -> Path:
    """Compile the firmware with the host hal (cached by source hash); the .so path.

    Raises
    ------
    LinkError
        When no C compiler is found or the firmware does not compile.
    """
    compiler = find_compiler()
    if compiler is None:
        raise LinkError("firmware host build: no C compiler found (set $CC or install gcc)")
    digest = hashlib.sha256(" ".join((compiler, *CFLAGS)).encode())
    for path in sorted(FIRMWARE_DIR.glob("*.[ch]")):
        digest.update(path.name.encode() + path.read_bytes())
    target = cache_dir() / f"wmr_firmware_{digest.hexdigest()[:16]}.so"
    if target.exists():
        return target
    with tempfile.TemporaryDirectory(dir=cache_dir()) as tmp:
        out = Path(tmp) / "fw.so"
        cmd = [compiler, *CFLAGS, *map(str, _sources()), "-o", str(out)]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            raise LinkError(f"firmware host build failed: {done.stderr.strip()[:500]}")
        os.replace(out, target)
    return target


class HostFirmware:
    """One firmware instance in this process (the library holds a single board).

    Parameters
    ----------
    build_id : int
        Build id HELLO reports (u32).
    gain_hash : int
        Gain-set hash HELLO reports (u32).
    clock_ms : int
        Board clock at power-on [ms].
    """

    def __init__(self, build_id: int = 0, gain_hash: int = 0, clock_ms: int = 0) -> None:
        lib = ctypes.CDLL(str(build_host_library()))
        u8p = ctypes.POINTER(ctypes.c_uint8)
        lib.host_reset.argtypes = [ctypes.c_uint32] * 3
        lib.host_rx_push.argtypes = [u8p, ctypes.c_uint32]
        lib.host_rx_push.restype = ctypes.c_uint32
        lib.host_tx_take.argtypes = [u8p, ctypes.c_uint32]
        lib.host_tx_take.restype = ctypes.c_uint32
        lib.host_set_millis.argtypes = [ctypes.c_uint32]
        lib.host_set_encoders.argtypes = [ctypes.c_int32, ctypes.c_int32]
        lib.host_get_pwm.argtypes = [ctypes.POINTER(ctypes.c_int16)]
        lib.host_state.restype = ctypes.c_uint8
        lib.host_flags.restype = ctypes.c_uint8
        lib.host_counters.argtypes = [ctypes.POINTER(ctypes.c_uint32)]
        self._lib = lib
        self._tx = (ctypes.c_uint8 * 4096)()
        self.clock_ms = clock_ms
        lib.host_reset(clock_ms, build_id, gain_hash)

    def set_clock(self, clock_ms: int) -> None:
        """Set the board's ms clock (wraps at 2^32) [ms]."""
        self.clock_ms = clock_ms
        self._lib.host_set_millis(clock_ms & 0xFFFFFFFF)

    def receive(self, data: bytes) -> bytes:
        """Deliver ``data`` to the UART, polling as the queue fills; the bytes sent back."""
        out = bytearray()
        view = memoryview(bytes(data))
        while view:
            buf = (ctypes.c_uint8 * len(view)).from_buffer_copy(view)
            taken = self._lib.host_rx_push(buf, len(view))
            view = view[taken:]
            out += self.poll()
        return bytes(out) if data else self.poll()

    def poll(self) -> bytes:
        """Run the firmware's main-loop poll once; the bytes it transmitted."""
        self._lib.host_poll()
        n = self._lib.host_tx_take(self._tx, len(self._tx))
        return bytes(self._tx[:n])

    def set_encoders(self, enc1: int, enc2: int) -> None:
        """Set the encoder counts the firmware reads (right, left)."""
        self._lib.host_set_encoders(enc1, enc2)

    def pwm(self) -> tuple[int, int]:
        """The last motor command, right and left (Q5.10 [N m])."""
        out = (ctypes.c_int16 * 2)()
        self._lib.host_get_pwm(out)
        return out[0], out[1]

    @property
    def state(self) -> str:
        """``"disarmed"``, ``"armed"``, ``"tripped"`` or ``"estop"``."""
        return _STATE_NAMES[self._lib.host_state()]

    @property
    def flags(self) -> int:
        """State flags as HELLO and STATUS report them."""
        return int(self._lib.host_flags())

    def counters(self) -> dict[str, int]:
        """The firmware's receive counters and the host transmit overrun count."""
        out = (ctypes.c_uint32 * 5)()
        self._lib.host_counters(out)
        return dict(zip(("good", "bad_crc", "bad_length", "dropped", "tx_overrun"), out,
                        strict=True))
