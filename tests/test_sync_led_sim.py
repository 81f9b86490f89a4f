"""The sync LED as the simulated camera sees it: both device cores expose the pin, on device time.

The virtual device (:class:`~sim_backend.device.core.VirtualDevice`) and the firmware in simavr
(:class:`~sim_backend.avr.device.FirmwareDevice`) give ``sync_led`` (the level now) and
``sync_edges`` (device time in s, level after the edge), as docs/simulator.md documents for the
camera renderer. The edges they show must be the ones the device reports over the wire: the
same levels, and the same times: exactly for the virtual device; on the AVR, where the firmware
writes the real pin (A0) right after reading micros(), the edges are in simulation time (the
cycle count, the physics' and the camera's clock) and micros() runs a constant 0.37 ms behind it
(Timer0 starts after the C runtime and the core's init()), so the lag is that constant within a
few microseconds.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Protocol

from eccbridge import protocol as p
from eccbridge.protocol.sync import edge_level
from sim_backend.device.core import VirtualDevice

sys.path.insert(0, str(Path(__file__).parent / "conformance"))
from backends import firmware_elf


class Core(Protocol):
    sync_led: bool

    def feed(self, data: bytes) -> None: ...
    def step(self) -> None: ...
    def drain(self) -> bytes: ...

    @property
    def sync_edges(self) -> object: ...


def run(core: Core, ms: int) -> list[p.Event]:
    """Enable the sync output, step ``ms`` ticks; the SYNC_EDGE events it sent."""
    dec = p.StreamDecoder()
    core.feed(b"\0" + p.encode(p.SetSync(1, 0x1234), 1))
    events: list[p.Event] = []
    for i in range(ms):
        if i % 100 == 99:
            core.feed(p.encode(p.Heartbeat(), 2 + i))
        core.step()
        events += [
            f.msg
            for f in dec.feed(core.drain())
            if isinstance(f.msg, p.Event) and f.msg.event == p.EventCode.SYNC_EDGE
        ]
    return events


def lags(edges: list[tuple[float, bool]], events: list[p.Event]) -> list[float]:
    """Each pin edge's time after the t_us its EVENT reports, in s; checks levels and counts."""
    assert len(events) >= 8
    assert len(edges) == len(events)
    for (_, level), ev in zip(edges, events, strict=True):
        assert level == edge_level(ev.detail)
    return [t_s - ev.t_us * 1e-6 for (t_s, _), ev in zip(edges, events, strict=True)]


def test_virtual_device_shows_the_reported_edges() -> None:
    dev = VirtualDevice()
    events = run(dev, 1200)
    edges = list(dev.sync_edges)
    assert max(abs(lag) for lag in lags(edges, events)) < 1e-9
    assert dev.sync_led == edges[-1][1]


def test_firmware_in_simavr_drives_the_real_pin() -> None:
    from sim_backend.avr.device import FirmwareDevice

    dev = FirmwareDevice(firmware_elf())
    try:
        for _ in range(50):  # boot: the sketch is up within a few ms of device time
            dev.step()
        dev.drain()
        events = run(dev, 1200)
        edges = list(dev.sync_edges)
        lag = sorted(lags(edges, events))
        print(f"pin edge after the reported t_us: {lag[0] * 1e6:.1f}..{lag[-1] * 1e6:.1f} us")
        assert lag[0] > 0.0 and lag[-1] < 1e-3
        assert lag[-1] - lag[0] < 8e-6  # micros() counts in 4 us steps
        assert dev.sync_led == edges[-1][1]
    finally:
        dev.close()
