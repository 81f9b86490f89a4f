"""Benchmark of the virtual device: the core share it needs in real time, and its top speed-up.

Run ``python benchmarks/bench_sim_device.py`` from the repository root (``--quick`` for a short
run). The workload is the one issue 13 names: 1 kHz control (both wheels in closed-loop speed
control on the physics), telemetry at 500 Hz on a 1 Mbaud line, a host reading the pty and
sending heartbeats. The body is the device's default, the planar model (``--model line`` for the
paper's 1-D model); ``--w1-speed 0`` keeps wheel 1 still. Measured in the same run, each the best
and the median of three (the machine is shared and noisy), for the native device (the sketch's
C++, :mod:`sim_backend.device.native_device`) and, as the baseline, the Python port of the
firmware (``ECCBRIDGE_DEVICE_NATIVE=0``), as ratios:

1. **core share in real time**: ``eccbridge sim``'s server loop (:class:`SimServer`: pty,
   ``select``, line pacing, device, physics) runs for a few seconds of wall time while a pyserial
   client in another process reads its pty; the share is the server thread's CPU time over the
   wall time (``time.thread_time``), goal < 5 % (issue 13). Also with the ground truth, and, as
   the floor of the server itself, a null device that runs no ticks at all;
2. **flat out**: the same device and line advanced as fast as possible (no pacing, no pty; the
   host's decoding of what arrives is done after the clock stops): device seconds per CPU
   second, the upper bound of any speed-up; goal >= 40x real time;
3. **sustained speed-up** (native device): the real-time server at rising ``--speed`` until it
   falls behind (the driver's worst lag over 20 ms of wall time, device time short of speed x
   wall by more than 2 %, device time slipped, or a telemetry frame lost on the way to the host,
   whose reader is one Python process decoding every frame); the highest speed it held in one of
   two tries.

A run in which the planar model stops (it cannot follow every gait) is said so, since a stopped
model costs nothing.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import statistics
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from multiprocessing.queues import Queue
from typing import Any

import serial

from eccbridge import protocol as p
from sim_backend.device.body import BodyModel, LineModel, PlanarModel
from sim_backend.device.native_device import library
from sim_backend.transports.options import SimOptions
from sim_backend.transports.server import SimServer

BAUD = 1_000_000
TEL_HZ = 500
REPEATS = 3
MODEL: BodyModel = PlanarModel()
"""The body (``--model``): the planar model by default, as the simulated device."""
W1_SPEED = -8.0
"""Wheel 1's speed setpoint (``--w1-speed``); wheel 0's is 10 rad/s."""
BACKENDS = ("native", "python")


@dataclass
class RealTime:
    speed: float
    wall_s: float
    cpu_s: float
    device_s: float
    max_lag_s: float
    telemetry: int
    tel_lost: int
    slipped_s: float

    @property
    def share(self) -> float:
        return self.cpu_s / self.wall_s

    @property
    def held(self) -> bool:
        return (
            self.max_lag_s < 0.020
            and self.device_s >= 0.98 * self.speed * self.wall_s
            and self.tel_lost == 0
            and self.slipped_s == 0.0
        )


@contextmanager
def backend(name: str) -> Iterator[None]:
    """Devices built inside run on ``name``: the native device or the Python port."""
    before = os.environ.get("ECCBRIDGE_DEVICE_NATIVE")
    os.environ["ECCBRIDGE_DEVICE_NATIVE"] = "1" if name == "native" else "0"
    try:
        yield
    finally:
        if before is None:
            del os.environ["ECCBRIDGE_DEVICE_NATIVE"]
        else:
            os.environ["ECCBRIDGE_DEVICE_NATIVE"] = before


def setup_commands(ground_truth: bool, w1_speed: float) -> list[p.Message]:
    return [
        p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH),
        p.SetWatchdog(10000),
        p.SetTelemetry(TEL_HZ, 1 if ground_truth else 0),
        p.SetSpeed(3, 10.0, w1_speed),
    ]


def _client(
    path: str,
    speed: float,
    ground_truth: bool,
    w1_speed: float,
    ready: Any,
    done: Any,
    out: Queue[tuple[int, int]],
) -> None:
    """The host, in its own process: set up, then read and decode the pty, heartbeats on time."""
    port = serial.Serial(path, BAUD, timeout=0.05)
    dec = p.StreamDecoder()
    tel: list[int] = []
    try:
        for seq, msg in enumerate(setup_commands(ground_truth, w1_speed), start=1):
            port.write(p.encode(msg, seq))
        ready.set()
        beat = time.monotonic()
        seq = 100
        while not done.is_set():
            for f in dec.feed(port.read(max(1, port.in_waiting))):
                if isinstance(f.msg, p.Telemetry):
                    tel.append(f.msg.tel_seq)
            if time.monotonic() - beat > 0.1 / speed:
                seq += 1
                port.write(p.encode(p.Heartbeat(), seq))
                beat = time.monotonic()
    finally:
        port.close()
    lost = (tel[-1] - tel[0] + 1 - len(tel)) if tel else 0
    out.put((len(tel), lost))


class NullDevice:
    """A device core whose ticks cost nothing and send nothing, but which plans telemetry as the
    workload's (every second tick), so that the server wakes as often: what it costs by itself."""

    tick_s = 0.001

    def __init__(self) -> None:
        self.ticks = 0

    def feed(self, data: bytes) -> None:
        """Bytes arrive and are forgotten."""

    def run_ticks(self, n: int, *_args: object) -> tuple[int, list[tuple[int, bytes]]]:
        """``n`` ticks that do nothing."""
        self.ticks += n
        return n, []

    def step(self) -> None:
        """A tick that does nothing."""
        self.ticks += 1

    def drain(self) -> bytes:
        """Nothing to send."""
        return b""

    def ticks_to_output(self) -> int | None:
        """The next even tick."""
        return self.ticks % 2


def real_time(
    speed: float, seconds: float, ground_truth: bool = False, null: bool = False
) -> RealTime:
    """The server in this process's main thread, the host in another; server CPU over wall.

    The clock starts once the host has opened the pty and sent its setup, so start-up time of
    the client process does not dilute the share.
    """
    server = SimServer(SimOptions(MODEL, baud=BAUD, speed=speed), on_notice=lambda _text: None)
    if null:
        server.link.device = NullDevice()
    ctx = multiprocessing.get_context("spawn")
    queue: Queue[tuple[int, int]] = ctx.Queue()
    ready, done = ctx.Event(), ctx.Event()
    client = ctx.Process(
        target=_client, args=(server.path, speed, ground_truth, W1_SPEED, ready, done, queue)
    )
    client.start()
    stopper = threading.Timer(seconds, server.stop)
    try:
        if not ready.wait(30):
            raise RuntimeError("the benchmark client did not start")
        stopper.start()
        c0 = time.thread_time()
        w0 = time.monotonic()
        server.serve()
        cpu = time.thread_time() - c0
        wall = time.monotonic() - w0
        done.set()
        n_tel, lost = queue.get(timeout=30)
        client.join(timeout=30)
    finally:
        stopper.cancel()
        done.set()
        server.close()
    _warn_if_stopped(server.link.device)
    driver = server.driver
    return RealTime(
        speed, wall, cpu, server.link.now_s, driver.max_lag_s, n_tel, lost, driver.slipped_s
    )


def _warn_if_stopped(dev: object) -> None:
    """A stopped model costs nothing: say so, since the numbers then do not measure it."""
    error = getattr(dev, "model_error", None)
    if error is not None:
        print(f"  (the model stopped during this run: {error})")


def flat_out(device_s: float, ground_truth: bool = False) -> float:
    """Device seconds per CPU second with no pacing: the same device and line, host drained."""
    link = SimOptions(MODEL, baud=BAUD).build_link(measure_loop=True)
    for seq, msg in enumerate(setup_commands(ground_truth, W1_SPEED), start=1):
        link.host_write(p.encode(msg, seq))
    received = bytearray()
    ticks = int(device_s * 1000)
    c0 = time.process_time()
    for k in range(0, ticks, 10):
        if k % 100 == 0:
            link.host_write(p.encode(p.Heartbeat(), 1000 + k // 100))
        link.advance(10)
        received += link.host_read()
    cpu = time.process_time() - c0
    tel = [f for f in p.StreamDecoder().feed(bytes(received)) if isinstance(f.msg, p.Telemetry)]
    if len(tel) < 0.9 * TEL_HZ * device_s:
        raise RuntimeError(f"flat out: only {len(tel)} telemetry frames in {device_s:g} s")
    _warn_if_stopped(link.device)
    return device_s / cpu


def best_median(runs: list[float], best: Callable[[list[float]], float]) -> tuple[float, float]:
    return best(runs), statistics.median(runs)


def _row(name: str, runs: list[RealTime]) -> None:
    shares = [100 * r.share for r in runs]
    lag = max(r.max_lag_s for r in runs)
    tel = sum(r.telemetry for r in runs)
    lost = sum(r.tel_lost for r in runs)
    print(
        f"{name:<40} {min(shares):6.1f} {statistics.median(shares):6.1f} {1000 * lag:7.1f}"
        f" {tel:6d} {lost:5d}"
    )


def main() -> None:
    global MODEL, W1_SPEED
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs")
    ap.add_argument("--model", choices=("planar", "line"), default="planar", help="the body")
    ap.add_argument("--w1-speed", type=float, default=-8.0, help="wheel 1's setpoint, rad/s")
    args = ap.parse_args()
    MODEL = PlanarModel() if args.model == "planar" else LineModel()
    W1_SPEED = args.w1_speed
    secs = 2.0 if args.quick else 4.0
    if library() is None:
        sys.exit("bench_sim_device: the native device does not build here (g++, the sketch)")
    print("eccbridge virtual device benchmark: 1 kHz control, 500 Hz telemetry, 1 Mbaud")
    print(f"model={args.model}, speed setpoints: wheel 0 10 rad/s, wheel 1 {W1_SPEED:g} rad/s")
    print(f"python {sys.version.split()[0]}, best and median of {REPEATS}")
    print()
    print(f"{'real time (x1): server thread':<40} {'best %':>6} {'med %':>6} {'lag ms':>7}"
          f" {'tel':>6} {'lost':>5}")  # fmt: skip
    _row("null device (the server alone)", [real_time(1.0, secs, null=True) for _ in "abc"])
    share: dict[tuple[str, bool], list[RealTime]] = {}
    for name in BACKENDS:
        for gt in (False, True):
            with backend(name):
                runs = [real_time(1.0, secs, ground_truth=gt) for _ in range(REPEATS)]
            share[name, gt] = runs
            _row(f"{name}{' + ground truth' if gt else ''}", runs)
    print()
    print(f"{'flat out: x real time (CPU)':<40} {'best':>6} {'median':>7}")
    flat: dict[tuple[str, bool], tuple[float, float]] = {}
    for name in BACKENDS:
        for gt in (False, True):
            device_s = 4.0 * secs if name == "native" else secs
            with backend(name):
                runs = [flat_out(device_s, gt) for _ in range(REPEATS)]
            flat[name, gt] = best_median(runs, max)
            b, m = flat[name, gt]
            print(f"{name + (' + ground truth' if gt else ''):<40} {b:6.1f}x {m:6.1f}x")
    print()
    best = 1.0
    speed = 2.0
    bound = flat["native", False][0]
    print(f"{'sustained (native)':<18} {'core %':>7} {'lag ms':>7} {'dev/wall':>8} {'tel':>6}"
          f" {'lost':>5}")  # fmt: skip
    with backend("native"):
        while speed <= 0.9 * bound * 2:
            held = False
            for _attempt in range(2):  # a second try: one stall of a shared machine is no verdict
                r = real_time(speed, secs / 2)
                held = r.held
                mark = "held" if held else "fell behind"
                print(
                    f"{f'x{speed:g}':<18} {100 * r.share:7.1f} {1000 * r.max_lag_s:7.2f} "
                    f"{r.device_s / r.wall_s:8.2f} {r.telemetry:6d} {r.tel_lost:5d}  {mark}"
                )
                if held:
                    break
            if not held:
                break
            best = speed
            speed *= 1.5 if speed >= 8 else 2.0
    native_share = [100 * r.share for r in share["native", False]]
    python_share = [100 * r.share for r in share["python", False]]
    nb, nm = min(native_share), statistics.median(native_share)
    fb, fm = flat["native", False]
    pb = flat["python", False][0]
    print()
    print(
        f"core share at x1 (native): best {nb:.1f} %, median {nm:.1f} % (goal < 5 %: "
        f"{'met' if nb < 5 else 'NOT met'} on the best, {'met' if nm < 5 else 'NOT met'} on the"
        f" median); the Python port: best {min(python_share):.1f} %"
    )
    print(
        f"flat out (native): best x{fb:.1f}, median x{fm:.1f} real time (goal >= x40: "
        f"{'met' if fb >= 40 else 'NOT met'} on the best, {'met' if fm >= 40 else 'NOT met'} on"
        f" the median); x{fb / pb:.1f} the Python port's best (x{pb:.1f})"
    )
    print(f"highest sustained speed-up (native): x{best:g}")


if __name__ == "__main__":
    main()
