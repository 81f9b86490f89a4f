"""Rerun logger benchmark: the CPU share logging adds at 1 kHz telemetry, and bytes per second.

Run from the repository root::

    .venv/bin/python benchmarks/bench_rerun.py [SECONDS]

``eccbridge sim --baud 1000000`` serves the simulated rig on a pseudo-terminal in a subprocess
(so the simulator's own CPU is not counted); this process opens it with the rig client and asks
for telemetry, 1000 Hz (telemetry only, the drawing's dials from the encoder counts) and 500 Hz
with ground truth (the cap at 1 Mbaud for both frames; forces, true angles, displacement). For
each, in the same run and alternating (baseline, logged, baseline, logged) so that drift hits
both alike: the host's CPU time (``time.process_time``, all threads, Rerun's own included) over
wall time, once with nothing but a counting listener and once with the
:class:`~eccbridge.recording.rerun_logger.RerunLogger` attached and a file sink. The difference
is what logging adds, as a share of one core (goal: under 5 %). Bytes per second: the ``.rrd``
size over the device time it covers.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from eccbridge.recording import rerun_logger as rl
from eccbridge.rig import Rig, Sample

SECONDS = float(sys.argv[1]) if len(sys.argv) > 1 else 5.0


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


def measure(rig: Rig, rrd: Path | None) -> tuple[float, int, float, int]:
    """(CPU share, samples, device seconds, file bytes) of SECONDS s, logged to ``rrd`` or not."""
    counter = Counter()
    logger: rl.RerunLogger | None = None
    if rrd is not None:
        rec = rl.open_stream(rrd, False, warn=print)
        assert rec is not None
        logger = rl.RerunLogger(rec, counts_per_rev=rig.info.counts_per_rev if rig.info else 1920)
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


def main() -> None:
    sim = subprocess.Popen(
        [str(Path(sys.executable).with_name("eccbridge")), "sim", "--baud", "1000000"],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert sim.stdout is not None
    path = sim.stdout.readline().strip()
    rows = []
    try:
        with tempfile.TemporaryDirectory() as tmp, Rig.open(path, 1_000_000) as rig:
            for rate, truth in ((1000, False), (500, True)):
                granted = rig.set_telemetry(rate, ground_truth=truth)
                rig.set_duty(d0=-1.0, d1=0.6)
                time.sleep(0.5)
                base: list[float] = []
                logged: list[float] = []
                got = (0, 0.0, 0)
                for k in range(2):
                    base.append(measure(rig, None)[0])
                    share, n, span, size = measure(rig, Path(tmp) / f"b{rate}-{k}.rrd")
                    logged.append(share)
                    got = (n, span, size)
                rig.stop()
                b, g = sum(base) / len(base), sum(logged) / len(logged)
                n, span, size = got
                rows.append((granted, truth, n / span, b, g, size / span, size / n))
    finally:
        sim.send_signal(signal.SIGINT)
        sim.wait(10)
    print(f"Rerun logger, {SECONDS:g} s per phase, 2 phases each, file sink")
    print(
        f"{'telemetry':>10} {'truth':>5} {'samples/s':>9} {'cpu base':>9} {'cpu logged':>10} "
        f"{'added':>7} {'bytes/s':>9} {'bytes/sample':>12}"
    )
    for granted, truth, sps, b, g, bps, bpsample in rows:
        print(
            f"{granted:>7} Hz {truth!s:>5} {sps:>9.0f} {b * 100:>8.1f}% {g * 100:>9.1f}% "
            f"{(g - b) * 100:>6.1f}% {bps:>9.0f} {bpsample:>12.1f}"
        )
    worst = max(g - b for _, _, _, b, g, _, _ in rows)
    print(f"goal: added under 5 % of one core: {'met' if worst < 0.05 else 'NOT met'}")


if __name__ == "__main__":
    main()
