"""Rerun logger benchmark: the CPU share logging adds at 1 kHz telemetry, and bytes per second.

Run from the repository root::

    .venv/bin/python benchmarks/bench_rerun.py [SECONDS]

``eccbridge sim --baud 1000000`` serves the simulated rig on a pseudo-terminal in a subprocess
(so the simulator's own CPU is not counted); this process opens it with the rig client and asks
for telemetry, 1000 Hz (telemetry only, the drawing's dials from the encoder counts) and 500 Hz
with ground truth (the cap at 1 Mbaud for both frames; forces, true angles, displacement). Each
with a file sink (``--save``: batches every 0.5 s) and with a file sink and a live view
(``--save --connect``: batches every 0.2 s, streamed to a headless ``rerun --serve-grpc`` in
another process, which stands for the viewer). For each, in the same run and alternating
(baseline, logged) three times so that drift hits both alike: the host's CPU time
(``time.process_time``, all threads, Rerun's own included) over wall time, once with nothing
but a counting listener and once with the :class:`~eccbridge.recording.rerun_logger.RerunLogger`
attached. The difference of each pair is what logging adds, as a share of one core; the table
gives the best and the median of the three (goal: the median under 5 %). Bytes per second: the
``.rrd`` size over the device time it covers.

A second table measures the logger alone, without the rig and the simulator (whose own timing
on a loaded machine makes the first table noisy): synthetic samples of 60 s of device time are
fed to :class:`~eccbridge.recording.rerun_logger.ColumnLogger` in batches of the worker's
intervals, file sink; the process's CPU time over the device time, best and median of 3.
"""

from __future__ import annotations

import math
import os
import resource
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from eccbridge import protocol as p
from eccbridge.recording import rerun_logger as rl
from eccbridge.recording.columns import samples_to_columns
from eccbridge.rig import Rig, Sample

SECONDS = float(sys.argv[1]) if len(sys.argv) > 1 else 5.0
REPEATS = 3
BIN = Path(sys.executable).parent


class Counter:
    """The baseline listener: as cheap as a listener can be."""

    def __init__(self) -> None:
        self.n = 0
        self.first: float | None = None
        self.last = 0.0

    def __call__(self, sample: Sample) -> None:
        self.n += 1
        if self.first is None:
            self.first = sample.t_s
        self.last = sample.t_s


def measure(rig: Rig, rrd: Path | None, connect: str | None) -> tuple[float, int, float, int]:
    """(CPU share, samples, device seconds, file bytes) of SECONDS s, logged to ``rrd`` or not."""
    counter = Counter()
    logger: rl.RerunLogger | None = None
    if rrd is not None:
        rec = rl.open_stream(rrd, False, connect=connect)
        assert rec is not None
        interval = rl.LIVE_INTERVAL_S if connect else rl.FILE_INTERVAL_S
        cpr = rig.info.counts_per_rev if rig.info else 1920
        logger = rl.RerunLogger(rec, counts_per_rev=cpr, interval_s=interval)
        rig.add_listener(logger)
    rig.add_listener(counter)
    c0, w0 = time.process_time(), time.perf_counter()
    time.sleep(SECONDS)
    if logger is not None:
        rig.remove_listener(logger)
        logger.close()  # the flush and footer are part of the cost
    c1, w1 = time.process_time(), time.perf_counter()
    rig.remove_listener(counter)
    span = counter.last - (counter.first or 0.0)
    size = rrd.stat().st_size if rrd is not None else 0
    if logger is not None:
        assert logger.error is None and logger.dropped == 0, (logger.error, logger.dropped)
    return (c1 - c0) / (w1 - w0), counter.n, span, size


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def synthetic(rate: int, truth: bool, n: int) -> list[Sample]:
    """``n`` samples at ``rate`` Hz, the wheels turning and the body moving."""
    out = []
    for i in range(n):
        t = i / rate
        tel = p.Telemetry(int(t * 1e6), i, 3 * i, 2 * i, 13.0 + math.sin(t), 0.5, 13.0, 0.0,
                          -32767, 1000, 4, 1, 0, 100, 0, 0, 0)  # fmt: skip
        g = p.GroundTruth(int(t * 1e6), 0.01 * t, 0.001 * t, 0.01 * t, 0.01, 0.0, 0.0, 9.0, 0.3,
                          0.1, -3.0 * t, 0.1 * t, 1, 0, 0) if truth else None  # fmt: skip
        out.append(Sample(t, i, tel, g))
    return out


def logger_alone(seconds: float = 60.0) -> list[tuple[int, bool, float, list[float]]]:
    """(rate, truth, interval, CPU shares of 3 runs) of the column logger fed in batches."""
    rows = []
    for rate, truth in ((1000, False), (500, True)):
        samples = synthetic(rate, truth, int(rate * seconds))
        wall = [1.7e9 + s.t_s for s in samples]
        for interval in (rl.FILE_INTERVAL_S, rl.LIVE_INTERVAL_S):
            step = int(rate * interval)
            shares = []
            for _ in range(REPEATS):
                with tempfile.TemporaryDirectory() as tmp:
                    rec = rl.open_stream(Path(tmp) / "a.rrd", False)
                    assert rec is not None
                    columns = rl.ColumnLogger(rec)
                    c0 = _cpu()
                    for k in range(0, len(samples), step):
                        columns.log_run(
                            samples_to_columns(samples[k : k + step], wall[k : k + step])
                        )
                    columns.finish()
                    rl.close_stream(rec)
                    shares.append((_cpu() - c0) / seconds)
            rows.append((rate, truth, interval, shares))
    return rows


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def main() -> None:
    sim = subprocess.Popen(
        [str(BIN / "eccbridge"), "sim", "--baud", "1000000"], stdout=subprocess.PIPE, text=True
    )
    port = free_port()
    viewer = subprocess.Popen(
        [str(BIN / "rerun"), "--serve-grpc", "--port", str(port), "--server-memory-limit", "200MB"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )  # fmt: skip
    connect = f"127.0.0.1:{port}"
    assert sim.stdout is not None
    path = sim.stdout.readline().strip()
    rows = []
    try:
        deadline = time.monotonic() + 30
        while not rl._port_open(port) and time.monotonic() < deadline:
            time.sleep(0.1)
        with (
            tempfile.TemporaryDirectory() as tmp,
            Rig.open(path, 1_000_000, command_timeout_s=1.0) as rig,
        ):
            # a loaded machine can stall the simulator's process for longer than the default
            # 0.5 s host watchdog; the benchmark measures the logger, not that
            rig.set_watchdog(10_000)
            for rate, truth in ((1000, False), (500, True)):
                for live in (False, True):
                    granted = rig.set_telemetry(rate, ground_truth=truth)
                    rig.set_duty(d0=-1.0, d1=0.6)
                    time.sleep(0.5)
                    added: list[float] = []
                    got = (0, 0.0, 0)
                    for k in range(REPEATS):
                        base = measure(rig, None, None)[0]
                        rrd = Path(tmp) / f"b{rate}-{live}-{k}.rrd"
                        share, n, span, size = measure(rig, rrd, connect if live else None)
                        added.append(share - base)
                        got = (n, span, size)
                    rig.stop()
                    n, span, size = got
                    rows.append((granted, truth, live, n / span, added, size / span, size / n))
    finally:
        sim.send_signal(signal.SIGINT)
        sim.wait(10)
        os.killpg(viewer.pid, signal.SIGTERM)
        viewer.wait(10)
    print(f"Rerun logger, {SECONDS:g} s per phase, {REPEATS} pairs (baseline, logged) each")
    print(
        f"{'telemetry':>10} {'truth':>5} {'sinks':>11} {'samples/s':>9} {'added best':>10} "
        f"{'median':>7} {'bytes/s':>9} {'bytes/sample':>12}"
    )
    worst = 0.0
    for granted, truth, live, sps, added, bps, bpsample in rows:
        median = statistics.median(added)
        worst = max(worst, median)
        sinks = "file+viewer" if live else "file"
        print(
            f"{granted:>7} Hz {truth!s:>5} {sinks:>11} {sps:>9.0f} {min(added) * 100:>9.1f}% "
            f"{median * 100:>6.1f}% {bps:>9.0f} {bpsample:>12.1f}"
        )
    print(f"goal: median added under 5 % of one core: {'met' if worst < 0.05 else 'NOT met'}")
    print()
    print("The logger alone (synthetic samples, no rig), CPU per device second, file sink")
    print(f"{'telemetry':>10} {'truth':>5} {'batches':>8} {'best':>6} {'median':>7}")
    for rate, truth, interval, shares in logger_alone():
        print(
            f"{rate:>7} Hz {truth!s:>5} {interval:>6g} s {min(shares) * 100:>5.1f}% "
            f"{statistics.median(shares) * 100:>6.1f}%"
        )


if __name__ == "__main__":
    main()
