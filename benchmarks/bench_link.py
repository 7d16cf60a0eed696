"""Round trip of wmr-link over a pty against the emulated board (the firmware's C in the loop).

Prints: the frame sizes of every message; the round trip of TORQUE_CMD -> STATUS with the
emulator pacing wire time at 115200 baud, against the targets p50 <= wire + 0.5 ms and
p99 <= wire + 1.5 ms (wire = both frames at 10 bit times per byte); the line utilisation at
50, 100 and 200 Hz; the same round trip with pacing off, and a bare pty echo (no firmware).
Run with ``nice``; a loaded machine shows in the p99.

    python benchmarks/bench_link.py [--n 2000] [--baud 115200]
"""

from __future__ import annotations

import argparse
import os
import threading
import time
import tty

import numpy as np

from wmr_opt.deploy import protocol as p
from wmr_opt.deploy.emulator import emulator_process, wire_time_s
from wmr_opt.deploy.link import Link

SAMPLES = {
    "HELLO request": p.HelloRequest(), "HELLO reply": p.HelloReply(1, 1, 1, 0),
    "TORQUE_CMD": p.TorqueCmd(-1536, 1536), "STATUS": p.Status(1, -1536, 1536, -10**6, 10**6,
                                                                 10**6),
    "ARM": p.Arm(), "ACK": p.Ack(p.ARM), "PARAM_SET": p.ParamSet(1, 4096),
    "PARAM_GET reply": p.ParamValue(1, 4096), "STATS reply": p.Stats(*(10**6,) * 4),
    "FAULT": p.Fault(1, p.ARM),
}


def frame_sizes() -> dict[str, int]:
    # worst case for COBS is no zeros at all; these values are typical
    return {name: len(m.encode(0x2A)) for name, m in SAMPLES.items()}


def round_trips(port: str, n: int, baud: int) -> np.ndarray:
    with Link(port, baud) as link:
        link.handshake()
        link.arm()
        for i in range(50):  # warm up
            link.torque(0.05, -0.05 if i % 2 else 0.05)
        link.stats.rtt_s.clear()
        for i in range(n):
            status = link.torque(0.05, -0.05 if i % 2 else 0.05)
            assert status is not None, "lost a STATUS"
        link.disarm()
        return np.asarray(link.stats.rtt_s) * 1e3


def bare_pty_echo(n: int, size: int) -> np.ndarray:
    master, slave = os.openpty()
    tty.setraw(slave)
    stop = threading.Event()

    def echo() -> None:
        while not stop.is_set():
            data = os.read(master, 4096)
            os.write(master, data)

    thread = threading.Thread(target=echo, daemon=True)
    thread.start()
    payload = bytes(range(1, size + 1))
    times = []
    for _ in range(n):
        t = time.perf_counter()
        os.write(slave, payload)
        got = b""
        while len(got) < size:
            got += os.read(slave, 4096)
        times.append((time.perf_counter() - t) * 1e3)
    stop.set()
    os.write(slave, b"x")
    thread.join(1)
    os.close(master)
    os.close(slave)
    return np.asarray(times)


def report(name: str, ms: np.ndarray, wire_ms: float | None = None) -> None:
    p50, p99 = np.percentile(ms, [50, 99])
    line = f"{name:<34} p50 {p50:6.3f} ms  p99 {p99:6.3f} ms  max {ms.max():6.3f} ms"
    if wire_ms is not None:
        ok50, ok99 = p50 <= wire_ms + 0.5, p99 <= wire_ms + 1.5
        line += (f"  | wire {wire_ms:.3f} ms: p50-wire {p50 - wire_ms:+.3f} "
                 f"({'ok' if ok50 else 'MISS'} <= 0.5), p99-wire {p99 - wire_ms:+.3f} "
                 f"({'ok' if ok99 else 'MISS'} <= 1.5); "
                 f"{np.mean(ms <= wire_ms + 1.5) * 100:.1f} % within wire + 1.5 ms")
    print(line)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--n", type=int, default=2000)
    parser.add_argument("--baud", type=int, default=115200)
    args = parser.parse_args()
    sizes = frame_sizes()
    print("frame sizes on the wire (bytes, delimiter included):")
    for name, size in sizes.items():
        print(f"  {name:<16} {size:3d}  ({wire_time_s(size, args.baud) * 1e3:.3f} ms)")
    cmd, status = sizes["TORQUE_CMD"], sizes["STATUS"]
    wire_ms = wire_time_s(cmd + status, args.baud) * 1e3
    print(f"line utilisation at {args.baud} baud (PC->board / board->PC):")
    for hz in (50, 100, 200):
        up, down = (wire_time_s(s, args.baud) * hz * 100 for s in (cmd, status))
        print(f"  {hz:3d} Hz: {up:5.1f} % / {down:5.1f} %  (cycle wire time "
              f"{wire_ms:.3f} ms of {1e3 / hz:.1f} ms)")
    with emulator_process(baud=args.baud) as port:
        report(f"paced TORQUE_CMD->STATUS ({args.baud})", round_trips(port, args.n, args.baud),
               wire_ms)
    with emulator_process(baud=0) as port:
        report("unpaced TORQUE_CMD->STATUS", round_trips(port, args.n, args.baud))
    report(f"bare pty echo ({cmd} bytes)", bare_pty_echo(args.n, cmd))


if __name__ == "__main__":
    main()
