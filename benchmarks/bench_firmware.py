"""Benchmark of the real firmware in simavr: control-loop time, CPU share, interrupt latency.

Run ``python benchmarks/bench_firmware.py`` from the repository root (``--quick`` for a short
run). It builds the Uno sketch with ``ECCB_TICK_PIN=1`` (D13 high while a control tick runs) and
runs it on the simavr harness (``sim_backend/avr``) in lockstep with the physics, so every number
is a count of emulated AVR cycles (16 MHz) and the same on every machine. Workload: 1 kHz control,
both wheels in closed-loop speed control at a setpoint (40 rad/s, the firmware's limit) the motors
cannot reach, so they run flat out at full duty (the highest encoder rate the model's motors
give); telemetry at the highest rate the firmware grants; a host heartbeat every 100 ms.

Reported, as shares of the 16000-cycle control period:

* **tick**: time D13 is high (the whole control tick, with the telemetry frame it builds and the
  interrupts that hit it): mean and worst in cycles and us, and the share of all cycles;
* **interrupts**: every handler from its vector to ``reti`` (encoders, Timer0, UART): share of all
  cycles, the part outside ticks, and the worst handler;
* **CPU share**: ticks plus the interrupts between them (the main loop's handling of the
  heartbeats is not counted: ~6 per second, each well under a tick);
* **latency**: from an encoder edge (or a received byte's stop bit) to its vector, mean and worst.
Goal (issue 8): under 25 % of the CPU at 1 kHz control with telemetry at its highest rate.
"""

from __future__ import annotations

import argparse
import tempfile
from dataclasses import dataclass
from pathlib import Path

from eccbridge import protocol as p
from eccbridge.firmware import build
from sim_backend.avr.device import FirmwareDevice
from sim_backend.avr.harness import VECTOR_NAMES
from sim_backend.device.body import LineModel
from sim_backend.transports.options import SimOptions

PERIOD = 16000  # cycles per 1 ms control tick
GOAL = 0.25


@dataclass(frozen=True, slots=True)
class Result:
    label: str
    tel_hz: int
    frames: int
    edges_per_s: float
    tick_mean: float
    tick_max: int
    tick_share: float
    isr_share: float
    isr_outside_share: float
    isr_max: int
    latency: tuple[tuple[str, float, int], ...]


def measure(
    elf: Path, baud: int, label: str, seconds: float, *, tel_hz: int = 65535, warmup: float = 0.4
) -> Result:
    # model=line: both wheels flat out lift a foot of the planar model after about 2 s, which
    # stops its wheels; the 1-D model keeps both spinning, so the edge rate is the highest
    link = SimOptions(firmware=str(elf), baud=baud, model=LineModel()).build_link()
    dev = link.device
    assert isinstance(dev, FirmwareDevice)
    seq = 0

    def send(msg: object) -> None:
        nonlocal seq
        seq += 1
        link.host_write(p.encode(msg, seq))  # type: ignore[arg-type]

    dec = p.StreamDecoder()
    granted = 0
    telemetry = 0

    def pump(ms: int) -> None:
        nonlocal granted, telemetry
        for k in range(ms):
            if (link.ticks + k) % 100 == 0:
                send(p.Heartbeat())
            link.advance(1)
            for frame in dec.feed(link.host_read()):
                if isinstance(frame.msg, p.Ack) and frame.msg.value and not granted:
                    granted = frame.msg.value
                if isinstance(frame.msg, p.Telemetry):
                    telemetry += 1

    link.advance(20)
    send(p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH))
    pump(10)
    send(p.SetTelemetry(tel_hz, 0))
    pump(10)
    send(p.SetSpeed(3, 40.0, -40.0))
    pump(round(warmup * 1000))
    dev.avr.set_measure(True)
    start, telemetry = dev.avr.cycle, 0
    pump(round(seconds * 1000))
    st = dev.avr.stats()
    span = dev.avr.cycle - start
    lat = tuple(
        (name, st.latency_total[i] / st.latency_n[i], st.latency_max[i])
        for i, name in enumerate(VECTOR_NAMES)
        if st.latency_n[i]
    )
    dev.close()
    return Result(
        label, granted, telemetry, st.edges / (span / 16e6),
        st.tick_total / max(1, st.tick_n), st.tick_max, st.tick_total / span,
        st.isr_total / span, st.isr_outside / span, st.isr_max, lat,
    )  # fmt: skip


def report(r: Result) -> None:
    us = 1 / 16.0
    print(f"{r.label}: telemetry {r.tel_hz} Hz granted ({r.frames} frames), "
          f"encoder edges {r.edges_per_s:,.0f}/s (both wheels)")  # fmt: skip
    print(f"  tick: mean {r.tick_mean:.0f} cycles ({r.tick_mean * us:.1f} us), worst {r.tick_max} "
          f"({r.tick_max * us:.1f} us = {r.tick_max / PERIOD:.0%} of the period); "
          f"share {r.tick_share:.1%}")  # fmt: skip
    cpu = r.tick_share + r.isr_outside_share
    print(f"  interrupts: share {r.isr_share:.1%} ({r.isr_outside_share:.1%} outside ticks), "
          f"worst handler {r.isr_max} cycles")  # fmt: skip
    print(
        f"  CPU share (ticks + interrupts between them): {cpu:.1%} "
        f"(goal < {GOAL:.0%}: {'met' if cpu < GOAL else 'NOT met'})"
    )
    for name, mean, worst in r.latency:
        print(f"  latency {name}: mean {mean:.0f} cycles ({mean * us:.1f} us), "
              f"worst {worst} ({worst * us:.1f} us)")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--quick", action="store_true", help="0.5 s of device time per case")
    args = parser.parse_args()
    seconds = 0.5 if args.quick else 2.0
    with tempfile.TemporaryDirectory(prefix="eccbridge-bench-fw-") as tmp:
        for baud in (115200, 1_000_000):
            elf = build(
                "uno",
                baud=baud,
                flags=["-DECCB_TICK_PIN=1"],
                build_dir=Path(tmp) / str(baud),
                toolchain="offline",
            ).elf
            label = f"Uno, {baud} baud, 1 kHz control, both wheels flat out"
            report(measure(elf, baud, label, seconds))
            if baud == 115200:
                report(measure(elf, baud, label + ", telemetry off", seconds, tel_hz=0))


if __name__ == "__main__":
    main()
