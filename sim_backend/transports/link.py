"""The serial line between host and virtual device, in device time, and its real-time pacing.

A real UART does not deliver a frame the instant it is written: at 115200 baud a 56-byte telemetry
frame takes 4.9 ms, and a host that only works because bytes arrive instantly would fail on the
rig. :class:`Wire` models one direction of the line (bytes arrive no faster than baud/10 per
second, plus an optional latency); :class:`SimLink` joins the device core, both wires, the faults
and the Arduino's reset-on-open delay, and advances them together one control tick at a time. It
has no threads and no I/O, so the same object serves lockstep tests (time moves only when the host
reads), the real-time pseudo-terminal and the TCP server. :class:`RealTimeDriver` maps wall-clock
time (times a speed factor) onto link time for the transports that run in real time.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from typing import Protocol

from eccbridge.errors import UsageError
from sim_backend.faults import Direction, FaultConfig, FaultInjector


class DeviceCore(Protocol):
    """What the link needs from a device: bytes in, one control tick, bytes out."""

    @property
    def tick_s(self) -> float: ...

    def feed(self, data: bytes) -> None: ...

    def step(self) -> None: ...

    def drain(self) -> bytes: ...


class Wire:
    """One direction of a serial line: a byte takes ``10/baud`` s (8N1), then ``latency_s``.

    Bytes are kept as segments of back-to-back bytes (``[arrival of first byte, bytes]``), so that a
    telemetry frame costs one append rather than one entry per byte.
    """

    def __init__(self, baud: int, latency_s: float = 0.0) -> None:
        if baud <= 0:
            raise UsageError(f"baud must be a positive integer, got {baud}")
        self.byte_s = 10.0 / baud
        self.latency_s = latency_s
        self._segments: deque[list[float | bytearray]] = deque()
        self._tx_free = -math.inf  # when the transmitter finishes the last byte given to it
        self._last_contiguous = False

    def send(self, data: bytes, t_s: float) -> None:
        """Hand ``data`` to the transmitter at time ``t_s``; it queues behind earlier bytes."""
        if not data:
            return
        busy = t_s <= self._tx_free
        start = self._tx_free if busy else t_s
        self._tx_free = start + len(data) * self.byte_s
        if busy and self._segments and self._last_contiguous:
            buf = self._segments[-1][1]
            assert isinstance(buf, bytearray)
            buf.extend(data)
        else:
            self._segments.append([start + self.byte_s + self.latency_s, bytearray(data)])
        self._last_contiguous = True

    def _ready_in(self, first: float, buf: bytearray, t_s: float) -> int:
        if first > t_s:
            return 0
        return min(len(buf), int((t_s - first) / self.byte_s + 1e-9) + 1)

    def ready(self, t_s: float) -> int:
        """How many bytes have arrived by ``t_s``."""
        n = 0
        for first, buf in self._segments:
            assert isinstance(first, float) and isinstance(buf, bytearray)
            k = self._ready_in(first, buf, t_s)
            n += k
            if k < len(buf):
                break
        return n

    def take(self, t_s: float, max_n: int | None = None) -> bytes:
        """Remove and return the bytes that have arrived by ``t_s`` (at most ``max_n``)."""
        out = bytearray()
        while self._segments and (max_n is None or len(out) < max_n):
            seg = self._segments[0]
            first, buf = seg
            assert isinstance(first, float) and isinstance(buf, bytearray)
            k = self._ready_in(first, buf, t_s)
            if max_n is not None:
                k = min(k, max_n - len(out))
            if k == 0:
                break
            out += buf[:k]
            if k == len(buf):
                self._segments.popleft()
                if not self._segments:
                    self._last_contiguous = False
            else:
                del buf[:k]
                seg[0] = first + k * self.byte_s
        return bytes(out)

    def backlog(self, t_s: float) -> int:
        """Bytes handed to the transmitter and not yet sent by ``t_s`` (its ring's fill)."""
        if self._tx_free <= t_s:
            return 0
        return math.ceil((self._tx_free - t_s) / self.byte_s - 1e-9)

    def next_arrival_s(self) -> float | None:
        """When the next byte not yet taken arrives, or None if the wire is empty."""
        return self._segments[0][0] if self._segments else None  # type: ignore[return-value]

    @property
    def pending(self) -> int:
        """Bytes sent and not yet taken."""
        total = 0
        for _first, buf in self._segments:
            assert isinstance(buf, bytearray)
            total += len(buf)
        return total

    def clear(self) -> None:
        """Forget every byte in flight (a reset of the other end)."""
        self._segments.clear()
        self._last_contiguous = False
        self._tx_free = -math.inf


class LinkDisconnected(Exception):
    """The simulated cable was pulled (fault ``disconnect_after_s``)."""


class SimLink:
    """Device core + both wires + faults + reset-on-open delay, advanced in control ticks.

    Time here is *link time*: seconds since the port was opened. The device boots after
    ``reset_delay_s`` (the Arduino's bootloader, which swallows what the host sends meanwhile) and
    counts its own time from then, as ``micros()`` does on the board. ``factory`` builds a fresh
    device; :meth:`reset` uses it to model a DTR reset.
    """

    def __init__(
        self,
        factory: Callable[[], DeviceCore],
        *,
        baud: int,
        faults: FaultConfig | None = None,
        reset_delay_s: float = 0.0,
    ) -> None:
        if not math.isfinite(reset_delay_s) or reset_delay_s < 0.0:
            raise UsageError(f"reset_delay_s must be >= 0, got {reset_delay_s!r}")
        self._factory = factory
        self.device = self._new_device()
        self.tick_s = self.device.tick_s
        self.baud = baud
        self.faults = faults or FaultConfig()
        self.injector = FaultInjector(self.faults)
        self.to_device = Wire(baud, self.faults.latency_s)
        self.to_host = Wire(baud, self.faults.latency_s)
        self.reset_delay_s = reset_delay_s
        self.ticks = 0
        self._boot_tick = math.ceil(reset_delay_s / self.tick_s - 1e-9)
        self.bytes_lost_in_bootloader = 0

    def _new_device(self) -> DeviceCore:
        device = self._factory()
        if hasattr(device, "tx_backlog"):
            # The firmware sends telemetry only when its transmit ring has room: show it the line.
            device.tx_backlog = lambda: self.to_host.backlog(self.now_s)
        return device

    @property
    def now_s(self) -> float:
        """Link time: the time up to which the device has been advanced."""
        return self.ticks * self.tick_s

    @property
    def disconnected(self) -> bool:
        """Whether the simulated cable has been pulled."""
        return self.injector.disconnected(self.now_s)

    def _check(self) -> None:
        if self.disconnected:
            raise LinkDisconnected(
                f"simulated disconnect after {self.faults.disconnect_after_s:g} s"
            )

    def reset(self) -> None:
        """A DTR pulse: the board reboots (a fresh device) and the bootloader delay starts again."""
        self.device = self._new_device()
        self.to_device.clear()
        self.to_host.clear()
        self._boot_tick = self.ticks + math.ceil(self.reset_delay_s / self.tick_s - 1e-9)

    def host_write(self, data: bytes, at_s: float | None = None) -> None:
        """The host transmits ``data`` at link time ``at_s`` (default: now); it reaches the device
        at the line's pace. A real-time driver passes the wall clock's link time, which lies
        within the tick being run."""
        self._check()
        t_s = self.now_s if at_s is None else at_s
        self.to_device.send(self.injector.mangle(bytes(data), Direction.TO_DEVICE), t_s)

    def advance(self, n_ticks: int = 1) -> None:
        """Run ``n_ticks`` ticks: deliver arrived bytes, step the device, queue its output."""
        device = self.device
        for _ in range(n_ticks):
            t = self.ticks * self.tick_s
            if self.to_device.pending:
                arrived = self.to_device.take(t)
                if arrived:
                    if self.ticks < self._boot_tick:
                        self.bytes_lost_in_bootloader += len(arrived)
                    else:
                        device.feed(arrived)
            if self.ticks >= self._boot_tick:
                device.step()
                out = device.drain()
                if out:
                    self.to_host.send(self.injector.mangle(out, Direction.TO_HOST), t)
            self.ticks += 1

    def advance_to(self, t_s: float) -> int:
        """Advance until link time reaches ``t_s``; returns the number of ticks run."""
        n = max(0, math.floor(t_s / self.tick_s + 1e-9) - self.ticks)
        if n:
            self.advance(n)
        return n

    def host_available(self) -> int:
        """Bytes that have reached the host by now."""
        self._check()
        return self.to_host.ready(self.now_s)

    def host_read(self, max_n: int | None = None) -> bytes:
        """Take the bytes that have reached the host by now (at most ``max_n``)."""
        self._check()
        return self.to_host.take(self.now_s, max_n)

    def next_host_arrival_s(self) -> float | None:
        """When the next byte for the host arrives (link time), if one is in flight."""
        return self.to_host.next_arrival_s()

    def lockstep_read(self, size: int, timeout_s: float | None, cap_s: float = 60.0) -> bytes:
        """Advance only as far as needed for ``size`` bytes, or by ``timeout_s`` of link time.

        This is the lockstep clock: the device runs exactly while the host waits, so a test's
        outcome does not depend on the machine's speed. ``timeout_s`` None (block) is bounded by
        ``cap_s`` of link time, so a silent device cannot hang a test forever.
        """
        limit = self.now_s + (cap_s if timeout_s is None else timeout_s)
        # Round up: a timeout shorter than a tick still lets one tick run, so time always moves.
        limit_ticks = max(self.ticks + 1, math.ceil(limit / self.tick_s - 1e-9))
        while self.host_available() < size and self.ticks < limit_ticks:
            nxt = self.to_host.next_arrival_s()
            if nxt is not None and self.to_host.pending >= size:
                # Bytes are in flight: jump straight to the tick where enough of them have arrived.
                need = nxt + (size - 1) * self.to_host.byte_s
                target = min(limit_ticks, max(self.ticks + 1, math.ceil(need / self.tick_s - 1e-9)))
                self.advance(target - self.ticks)
            else:
                self.advance(1)
        return self.host_read(size)


class RealTimeDriver:
    """Keeps a link's time at ``speed`` times the wall-clock time since :meth:`start`.

    ``max_lag_s`` records the worst delay (in wall seconds) between when a tick was due and when
    it ran, which is how the benchmark tells whether the device keeps up.
    """

    def __init__(
        self, link: SimLink, speed: float = 1.0, clock: Callable[[], float] = time.monotonic
    ) -> None:
        if not math.isfinite(speed) or speed <= 0.0:
            raise UsageError(f"speed must be a positive number, got {speed!r}")
        self.link = link
        self.speed = speed
        self.clock = clock
        self.t0 = clock()
        self.max_lag_s = 0.0

    def start(self) -> None:
        """Let link time 0 be now."""
        self.t0 = self.clock() - self.link.now_s / self.speed

    def link_time(self, wall: float) -> float:
        """The link time that wall-clock time ``wall`` corresponds to."""
        return (wall - self.t0) * self.speed

    def wall_time(self, link_s: float) -> float:
        """The wall-clock time at which link time ``link_s`` is due."""
        return self.t0 + link_s / self.speed

    def catch_up(self) -> int:
        """Run every tick that has started by now; returns how many ran.

        A tick runs at its start, as the firmware's does: it reads what has arrived, answers, and
        sets the motors for the period ahead. So a command is answered at the first tick after
        its last byte arrives, not one tick later.
        """
        before = self.clock()
        n = self.link.advance_to(self.link_time(before) + self.link.tick_s)
        if n:
            lag = self.clock() - self.wall_time(self.link.now_s)
            self.max_lag_s = max(self.max_lag_s, lag)
        return n

    def next_wake(self, period_s: float) -> float:
        """Wall-clock time of the next useful wake-up: a byte arriving or the next batch.

        While host bytes are on their way to the device, the next tick is the useful wake-up
        (the device answers on a tick), so a command's round trip is not stretched to the batch
        period.
        """
        wake = self.clock() + period_s
        nxt = self.link.next_host_arrival_s()
        if nxt is not None:
            wake = min(wake, self.wall_time(nxt))
        if self.link.to_device.pending:
            wake = min(wake, self.wall_time(self.link.now_s))
        return wake
