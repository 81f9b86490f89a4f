"""Benchmark of the virtual device: the core share it needs in real time, and its top speed-up.

Run ``python benchmarks/bench_sim_device.py`` from the repository root (``--quick`` for a short
run). The workload is the one the issue names: 1 kHz control (both wheels in closed-loop speed
control on the physics), telemetry at 500 Hz on a 1 Mbaud line, a host reading the pty and
sending heartbeats. The body is the device's default, the planar model (``--model line`` for the
paper's 1-D model); ``--w1-speed 0`` keeps wheel 1 still, a run the planar model can follow for
as long as it lasts (with wheel 1 driven it stops at the first pivot, which the benchmark then
says, since a stopped model costs nothing). Everything is measured in the same run, as ratios:

1. **core share in real time**: ``eccbridge sim``'s server loop (:class:`SimServer`: pty,
   ``select``, line pacing, device, physics) runs in a thread for a few seconds of wall time
   while a pyserial client reads its pty; the share is the server thread's CPU time over the wall
   time (``time.thread_time``), goal < 5 % (issue 13; it was < 25 %). Also without the physics's
   ground truth, and with.
2. **flat out**: the same device and line advanced as fast as possible (no pacing, no pty):
   device seconds per CPU second, the upper bound of any speed-up; goal >= 40x real time.
3. **sustained speed-up**: the real-time server at rising ``--speed`` until it falls behind
   (the driver's worst lag over 20 ms of wall time, device time short of speed x wall by more
   than 2 %, device time slipped, or a telemetry frame lost on the way to the host); the
   highest speed it held is reported. The host runs in its own process, as it does with
   ``eccbridge sim``.
"""

from __future__ import annotations

import argparse
import multiprocessing
import sys
import threading
import time
from dataclasses import dataclass
from multiprocessing.queues import Queue
from typing import Any

import serial

from eccbridge import protocol as p
from sim_backend.device.body import BodyModel, LineModel, PlanarModel
from sim_backend.device.core import VirtualDevice
from sim_backend.transports.options import SimOptions
from sim_backend.transports.server import SimServer

BAUD = 1_000_000
TEL_HZ = 500
MODEL: BodyModel = PlanarModel()
"""The body (``--model``): the planar model by default, as the simulated device."""
W1_SPEED = -8.0
"""Wheel 1's speed setpoint (``--w1-speed``); wheel 0's is 10 rad/s."""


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


def real_time(speed: float, seconds: float, ground_truth: bool = False) -> RealTime:
    """The server in this process's main thread, the host in another; server CPU over wall.

    The clock starts once the host has opened the pty and sent its setup, so start-up time of
    the client process does not dilute the share.
    """
    server = SimServer(SimOptions(MODEL, baud=BAUD, speed=speed), on_notice=lambda _text: None)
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
    dec = p.StreamDecoder()
    ticks = int(device_s * 1000)
    c0 = time.process_time()
    for k in range(0, ticks, 10):
        if k % 100 == 0:
            link.host_write(p.encode(p.Heartbeat(), 1000 + k // 100))
        link.advance(10)
        dec.feed(link.host_read())
    cpu = time.process_time() - c0
    assert isinstance(link.device, VirtualDevice)
    _warn_if_stopped(link.device)
    return device_s / cpu


def main() -> None:
    global MODEL, W1_SPEED
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs (about 15 s in all)")
    ap.add_argument("--model", choices=("planar", "line"), default="planar", help="the body")
    ap.add_argument("--w1-speed", type=float, default=-8.0, help="wheel 1's setpoint, rad/s")
    args = ap.parse_args()
    MODEL = PlanarModel() if args.model == "planar" else LineModel()
    W1_SPEED = args.w1_speed
    secs = 2.0 if args.quick else 5.0
    print("eccbridge virtual device benchmark: 1 kHz control, 500 Hz telemetry, 1 Mbaud")
    print(f"model={args.model}, speed setpoints: wheel 0 10 rad/s, wheel 1 {W1_SPEED:g} rad/s")
    print(f"python {sys.version.split()[0]}")
    print()
    print(
        f"{'run':<34} {'wall s':>7} {'cpu s':>7} {'core %':>7} {'lag ms':>7} "
        f"{'dev/wall':>8} {'tel':>6} {'lost':>5}"
    )
    rows = [
        ("real time (x1)", real_time(1.0, secs)),
        ("real time (x1) + ground truth", real_time(1.0, secs, ground_truth=True)),
    ]
    for name, r in rows:
        print(
            f"{name:<34} {r.wall_s:7.2f} {r.cpu_s:7.3f} {100 * r.share:7.1f} "
            f"{1000 * r.max_lag_s:7.2f} {r.device_s / r.wall_s:8.2f} {r.telemetry:6d} "
            f"{r.tel_lost:5d}"
        )
    bound = flat_out(4.0 * secs)
    bound_gt = flat_out(4.0 * secs, ground_truth=True)
    print(
        f"{'flat out (no pacing, no pty)':<34} {'':>7} {'':>7} {100 / bound:7.1f} {'':>7} "
        f"{bound:8.2f}"
    )
    print(
        f"{'flat out + ground truth':<34} {'':>7} {'':>7} {100 / bound_gt:7.1f} {'':>7} "
        f"{bound_gt:8.2f}"
    )
    best = 1.0
    speed = 2.0
    while speed <= 0.9 * bound * 2:
        r = real_time(speed, secs / 2)
        mark = "held" if r.held else "fell behind"
        print(
            f"{f'real time x{speed:g}':<34} {r.wall_s:7.2f} {r.cpu_s:7.3f} "
            f"{100 * r.share:7.1f} {1000 * r.max_lag_s:7.2f} {r.device_s / r.wall_s:8.2f} "
            f"{r.telemetry:6d} {r.tel_lost:5d}  {mark}"
        )
        if not r.held:
            break
        best = speed
        speed *= 1.5 if speed >= 8 else 2.0
    share = rows[0][1].share
    print()
    print(
        f"core share at 1 kHz control + 500 Hz telemetry: {100 * share:.1f} % "
        f"(goal < 5 %: {'met' if share < 0.05 else 'NOT met'})"
    )
    print(
        f"flat out: x{bound:.1f} real time (goal >= x40: {'met' if bound >= 40 else 'NOT met'}); "
        f"highest sustained speed-up: x{best:g}"
    )


if __name__ == "__main__":
    main()
