"""Host benchmark: command round trip through a pseudo-terminal, and host CPU at 1 kHz telemetry.

Run from the repository root::

    .venv/bin/python benchmarks/bench_host.py

1. **Round trip**: ``eccbridge sim --baud B`` in a subprocess, at 1 Mbaud and at 115200; the rig
   client sends ``HEARTBEAT`` commands (stop and wait, through :meth:`Rig.command`) and times each
   until its ACK. Baselines in the same run: the raw round trip of the same frame written and its
   ACK read with bare pyserial calls, no client; the wire's floor, the time the 8 bytes of
   HEARTBEAT and the 16 of its ACK take on the line (10 bits a byte); and a bare pty echo that
   answers after the floor with no simulator behind it (the operating system's and pyserial's
   share). Goals: the raw round trip within 1.5x the floor at both rates (the simulated line hands
   each frame to the device when its last byte arrives, and the answer leaves when it is made);
   the client's median under 2 ms at 1 Mbaud.
2. **CPU share**: 1000 Hz telemetry (the simulated firmware at 1 Mbaud grants it) received for
   ``SECONDS`` s; the host process's CPU time (``time.process_time``, all its threads) over the
   wall time. Goal: under 10 % of one core. Baseline: the same with telemetry off (the idle
   reader and heartbeats).
"""

from __future__ import annotations

import signal
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

import serial

from eccbridge import protocol as p
from eccbridge.rig import Rig

SECONDS = 5.0
N_ROUND_TRIPS = 500
ROUND_TRIP_BYTES = 8 + 16
"""HEARTBEAT and its ACK on the wire."""


def _percentile(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, int(q * len(s)))]


def raw_round_trips(path: str, n: int, baud: int = 1_000_000) -> list[float]:
    """Bare pyserial: write HEARTBEAT, block until its ACK decodes (after a HELLO)."""
    port = serial.Serial(path, baud, timeout=0.5)
    dec = p.StreamDecoder()
    out: list[float] = []
    try:
        port.write(b"\0" + p.encode(p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH), 1))
        time.sleep(0.2)
        port.reset_input_buffer()
        for i in range(n):
            seq = 100 + i
            t0 = time.perf_counter()
            port.write(p.encode(p.Heartbeat(), seq))
            done = False
            while not done:
                for f in dec.feed(port.read(max(1, port.in_waiting))):
                    done = done or (isinstance(f.msg, p.Ack) and f.msg.cmd_seq == seq)
            out.append(time.perf_counter() - t0)
    finally:
        port.close()
    return out


def client_round_trips(rig: Rig, n: int) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        rig.command(p.Heartbeat())
        out.append(time.perf_counter() - t0)
    return out


def cpu_share(rig: Rig, rate_hz: int, seconds: float) -> tuple[float, int, int]:
    """(CPU share of one core, granted rate, telemetry frames received)."""
    granted = rig.set_telemetry(rate_hz) if rate_hz else rig.set_telemetry(0)
    before = rig.stats.telemetry
    c0, w0 = time.process_time(), time.perf_counter()
    time.sleep(seconds)
    c1, w1 = time.process_time(), time.perf_counter()
    return (c1 - c0) / (w1 - w0), granted, rig.stats.telemetry - before


@contextmanager
def sim_server(baud: int) -> Iterator[str]:
    """``eccbridge sim --baud B`` in a subprocess; yields its pty path."""
    cmd = [sys.executable, "-c", "from eccbridge.cli import main; main()", "sim", "--baud",
           str(baud)]  # fmt: skip
    server = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    try:
        assert server.stdout is not None
        yield server.stdout.readline().strip()
    finally:
        server.send_signal(signal.SIGTERM)
        server.wait(timeout=10)


ECHO = """
import os, select, sys, time, tty
master, slave = os.openpty()
tty.setraw(slave)
print(os.ttyname(slave), flush=True)
delay = float(sys.argv[1])
while True:
    select.select([master], [], [])
    t = time.perf_counter()
    data = os.read(master, 4096)
    if data == b"q":
        break
    left = t + delay - time.perf_counter()
    if left > 1e-4:
        select.select([], [], [], left - 1e-4)
    while time.perf_counter() < t + delay:
        pass
    os.write(master, b"x" * 16)
"""
"""A pty that answers 16 bytes the wire's floor after 8 bytes arrive, as the simulator would with
no work to do: the operating system's and pyserial's share of a round trip, in the same run."""


def echo_round_trips(baud: int, n: int) -> list[float]:
    """Round trips through :data:`ECHO` (its answer delayed by the wire's floor at ``baud``)."""
    floor = ROUND_TRIP_BYTES * 10 / baud
    echo = subprocess.Popen(
        [sys.executable, "-c", ECHO, str(floor)], stdout=subprocess.PIPE, text=True
    )
    out: list[float] = []
    try:
        assert echo.stdout is not None
        with serial.Serial(echo.stdout.readline().strip(), baud, timeout=0.5) as port:
            for _ in range(n):
                t0 = time.perf_counter()
                port.write(b"y" * 8)
                got = 0
                while got < 16:
                    got += len(port.read(16 - got))
                out.append(time.perf_counter() - t0)
            port.write(b"q")
    finally:
        echo.wait(timeout=10)
    return out


def floor_ratios() -> list[float]:
    """The raw round trip against the wire's floor at both rates, in one run (returns 1 Mbaud's)."""
    fast: list[float] = []
    for baud in (1_000_000, 115200):
        floor = ROUND_TRIP_BYTES * 10 / baud
        with sim_server(baud) as path:
            raw = raw_round_trips(
                path, N_ROUND_TRIPS if baud > 115200 else N_ROUND_TRIPS // 5, baud
            )
        fast = fast or raw
        echo = echo_round_trips(baud, N_ROUND_TRIPS // 5)
        med, best = statistics.median(raw), min(raw)
        em = statistics.median(echo)
        print(f"round trip at {baud:>7} baud: wire floor {floor * 1e3:.3f} ms, raw median "
              f"{med * 1e3:.3f} ms (x{med / floor:.2f} of the floor; goal <= x1.5), best "
              f"{best * 1e3:.3f} ms (x{best / floor:.2f}), p99 "
              f"{_percentile(raw, 0.99) * 1e3:.3f} ms; a bare pty echo after the floor: median "
              f"{em * 1e3:.3f} ms (x{em / floor:.2f})")  # fmt: skip
    return fast


def main() -> None:
    raw = floor_ratios()
    with sim_server(1_000_000) as path, Rig.open(path, 1_000_000, reset_wait_s=0) as rig:
        ours = client_round_trips(rig, N_ROUND_TRIPS)
        idle, _, _ = cpu_share(rig, 0, SECONDS)
        busy, granted, frames = cpu_share(rig, 1000, SECONDS)
        lost = rig.stats.telemetry_lost
    rm, cm = statistics.median(raw), statistics.median(ours)
    print(f"round trip, raw pyserial : median {rm * 1e3:.3f} ms, p99 "
          f"{_percentile(raw, 0.99) * 1e3:.3f} ms")  # fmt: skip
    p99 = _percentile(ours, 0.99) * 1e3
    print(f"round trip, rig client   : median {cm * 1e3:.3f} ms, p99 {p99:.3f} ms "
          f"(x{cm / rm:.2f} of raw; goal median < 2 ms)")  # fmt: skip
    print(f"cpu, telemetry off       : {idle * 100:.1f} % of one core")
    print(f"cpu, telemetry {granted} Hz  : {busy * 100:.1f} % of one core "
          f"({frames / SECONDS:.0f} frames/s received, {lost} lost; goal < 10 %; "
          f"x{busy / max(idle, 1e-6):.1f} of idle)")  # fmt: skip


if __name__ == "__main__":
    main()
