"""The serial line between host and virtual device, in device time, and its real-time pacing.

A real UART does not deliver a frame the instant it is written: at 115200 baud a 56-byte telemetry
frame takes 4.9 ms, and a host that only works because bytes arrive instantly would fail on the
rig. :class:`Wire` models one direction of the line (bytes arrive no faster than baud/10 per
second, plus an optional latency); :class:`SimLink` joins the device core, both wires, the faults
and the Arduino's reset-on-open delay. It has no threads and no I/O, so the same object serves
lockstep tests (time moves only when the host reads), the real-time pseudo-terminal and the TCP
server. :class:`RealTimeDriver` maps wall-clock time (times a speed factor) onto link time for the
transports that run in real time.

**Sub-tick timing.** The device's control tick runs every 1 ms, but the firmware's UART does not
wait for it: the receive interrupt sees every byte as it arrives (it latches an ESTOP at the
frame's delimiter) and the main loop parses a frame, and sends its answer, as soon as the frame
is complete, between ticks. So the link hands the device each frame at the arrival time of its
last byte and stamps the answer with that time; only the tick's own output (telemetry, events)
leaves at the tick. Nothing here reads a clock: the times are arithmetic on link time, so a
lockstep run stays bit-for-bit repeatable.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from typing import Protocol

from eccbridge.errors import UsageError
from sim_backend.faults import Direction, FaultConfig, FaultInjector

MAX_SPEED = 1000.0
"""The highest ``speed`` accepted: far above what any device here keeps (tens of times real time
flat out); a faster request runs flat out and reports that it falls behind."""
SLICE_WALL_S = 0.005
"""Real time: the longest one :meth:`RealTimeDriver.run` computes before it returns, so that a
server that cannot keep up still reads its ports and sees signals between slices."""
LOOKAHEAD_S = 0.005
"""Real time: how far ahead of the wall clock the device may run while its input is known (the
bytes already on the wire), so that an answer is ready when its command's last byte arrives."""
MAX_BEHIND_S = 0.25
"""Real time: the most wall time the device may trail the clock before device time slips (a
short stall of a loaded machine is caught up; a device slower than real time is not)."""
MAX_IDLE_S = 0.02
"""Real time: the longest a device with no output planned is left without running its ticks
(the output it did not foresee, an event of a profile say, waits at most this long)."""
LATE_INPUT_S = 0.01
"""Real time: a device trailing the clock by more than this (wall time) gets the host's bytes at
its own present, so that it answers without first catching up."""


class DeviceCore(Protocol):
    """What the link needs from a device: bytes in, one control tick, bytes out.

    Between two :meth:`step` calls the link :meth:`feed` s the device one frame at a time (or the
    tail of one) at the time its last byte arrives and :meth:`drain` s at once what that made, as
    the firmware's main loop answers between ticks; after :meth:`step` it drains the tick's own
    output.
    """

    @property
    def tick_s(self) -> float: ...

    def feed(self, data: bytes) -> None: ...

    def step(self) -> None: ...

    def drain(self) -> bytes: ...


class BatchDevice(DeviceCore, Protocol):
    """A device that runs many ticks per call (the native virtual device): the same ticks as
    :meth:`step` and :meth:`drain` one by one, but it follows the line to the host itself."""

    def run_ticks(
        self, n: int, link_tick: int, tick_s: float, line: Wire, stop_on_output: bool
    ) -> tuple[int, list[tuple[int, bytes]]]:
        """Up to ``n`` ticks from the link's tick ``link_tick``: the ticks run and each tick's
        output with its link tick; ``stop_on_output`` ends the batch at the first output."""
        ...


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

    def take(self, t_s: float, max_n: int | None = None, *, until: int = -1) -> bytes:
        """Remove and return the bytes that have arrived by ``t_s`` (at most ``max_n``).

        With ``until`` a byte value, stop after the first such byte (a frame's delimiter).
        """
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
            stop = buf.find(until, 0, k) if until >= 0 else -1
            if stop >= 0:
                k = stop + 1
            out += buf[:k]
            if k == len(buf):
                self._segments.popleft()
                if not self._segments:
                    self._last_contiguous = False
            else:
                del buf[:k]
                seg[0] = first + k * self.byte_s
            if stop >= 0:
                break
        return bytes(out)

    def backlog(self, t_s: float) -> int:
        """Bytes handed to the transmitter and not yet sent by ``t_s`` (its ring's fill)."""
        if self._tx_free <= t_s:
            return 0
        return math.ceil((self._tx_free - t_s) / self.byte_s - 1e-9)

    @property
    def tx_free_s(self) -> float:
        """When the transmitter has sent the last byte given to it (-inf: never given one)."""
        return self._tx_free

    def next_arrival_s(self) -> float | None:
        """When the next byte not yet taken arrives, or None if the wire is empty."""
        return self._segments[0][0] if self._segments else None  # type: ignore[return-value]

    def last_arrival_s(self) -> float | None:
        """When the last byte in flight arrives, or None if the wire is empty."""
        return self._tx_free + self.latency_s if self._segments else None

    def next_delimiter_s(self, delimiter: int = 0) -> float | None:
        """When the next ``delimiter`` byte in flight arrives (a frame completes), if one is."""
        if not self._segments:
            return None
        for first, buf in self._segments:
            assert isinstance(first, float) and isinstance(buf, bytearray)
            i = buf.find(delimiter)
            if i >= 0:
                return first + i * self.byte_s
        return None

    def shift_back(self, dt_s: float, not_before: float) -> None:
        """Make every byte in flight arrive ``dt_s`` earlier, the first not before
        ``not_before`` (when the clock that stamped them slips)."""
        if not self._segments:
            return
        first = self._segments[0][0]
        assert isinstance(first, float)
        dt_s = min(dt_s, max(0.0, first - self.byte_s - not_before))
        for seg in self._segments:
            seg[0] -= dt_s  # type: ignore[operator]
        self._tx_free -= dt_s

    def earliest_new_arrival_s(self, t_s: float) -> float:
        """The earliest a byte handed to the transmitter at ``t_s`` or later can arrive."""
        return max(t_s, self._tx_free) + self.byte_s + self.latency_s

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

    Time here is *link time*: seconds since the port was opened. Tick ``k`` runs at ``k *
    tick_s``; :attr:`now_s` is the start of the next tick to run; :attr:`rx_s` is the device's
    present between ticks (the start of the last tick, or the arrival of the last frame handed to
    it since, never beyond :attr:`now_s`). The device boots
    after ``reset_delay_s`` (the Arduino's bootloader, which swallows what the host sends
    meanwhile) and counts its own time from then, as ``micros()`` does on the board. ``factory``
    builds a fresh device; :meth:`reset` uses it to model a DTR reset.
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
        self.rx_s = 0.0
        self.answer_due_s: float | None = None
        """When the last byte of the newest answer reaches the host, until the host has it."""
        self._boot_tick = math.ceil(reset_delay_s / self.tick_s - 1e-9)
        self.bytes_lost_in_bootloader = 0

    def _new_device(self) -> DeviceCore:
        device = self._factory()
        if hasattr(device, "tx_backlog"):
            # The firmware sends telemetry only when its transmit ring has room: show it the line.
            device.tx_backlog = lambda: self.to_host.backlog(self.rx_s)
        return device

    @property
    def now_s(self) -> float:
        """Link time: the start of the next tick, up to which the device has been advanced."""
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
        self.answer_due_s = None
        self._boot_tick = self.ticks + math.ceil(self.reset_delay_s / self.tick_s - 1e-9)

    def host_write(self, data: bytes, at_s: float | None = None) -> None:
        """The host transmits ``data`` at link time ``at_s`` (default: now); it reaches the device
        at the line's pace. A real-time driver passes the wall clock's link time."""
        self._check()
        t_s = self.now_s if at_s is None else at_s
        self.to_device.send(self.injector.mangle(bytes(data), Direction.TO_DEVICE), t_s)

    def deliver(self, t_s: float) -> bool:
        """Hand the device the host bytes that have arrived by ``t_s`` (at most :attr:`now_s`).

        Frame by frame, each at the arrival of its delimiter: what the device answers leaves
        then. Bytes that arrive while the bootloader runs are lost. Returns whether the device
        answered anything.
        """
        t_s = min(t_s, self.ticks * self.tick_s)
        wire = self.to_device
        device = self.device
        booted = self.ticks >= self._boot_tick
        answered = False
        while wire._segments:
            first = wire._segments[0][0]
            assert isinstance(first, float)
            if first > t_s:
                break
            data = wire.take(t_s, until=0)
            at = first + (len(data) - 1) * wire.byte_s
            if not booted:
                self.bytes_lost_in_bootloader += len(data)
                continue
            self.rx_s = at
            device.feed(data)
            out = device.drain()
            if out:
                answered = True
                self.to_host.send(self.injector.mangle(out, Direction.TO_HOST), at)
                self.answer_due_s = self.to_host.last_arrival_s()
        return answered

    def advance(self, n_ticks: int = 1, *, until_output: bool = False) -> int:
        """Run ``n_ticks`` ticks: deliver arrived bytes, step the device, queue its output.

        With ``until_output`` it stops after the first tick that put bytes on the line to the
        host (an answer or the tick's own output). Returns the ticks run. A device that runs
        batches of ticks (:class:`BatchDevice`) gets them between the arrivals of host bytes.
        """
        # the class's own method: a wrapper that forwards attributes (the camera's tap) wants
        # to see every tick, so it is stepped
        if getattr(type(self.device), "run_ticks", None) is not None:
            return self._advance_batches(n_ticks, until_output)
        device = self.device
        to_device, to_host = self.to_device, self.to_host
        tick_s = self.tick_s
        for ran in range(1, n_ticks + 1):
            t = self.ticks * tick_s
            sent = self.deliver(t) if to_device._segments else False
            self.rx_s = t
            if self.ticks >= self._boot_tick:
                device.step()
                out = device.drain()
                if out:
                    sent = True
                    to_host.send(self.injector.mangle(out, Direction.TO_HOST), t)
            self.ticks += 1
            if until_output and sent:
                return ran
        return n_ticks

    def _advance_batches(self, n_ticks: int, until_output: bool) -> int:
        """:meth:`advance` for a :class:`BatchDevice`: the same ticks, in as few calls as the
        host's bytes allow (a batch ends where the next of them arrives)."""
        device: BatchDevice = self.device  # type: ignore[assignment]
        to_device, to_host = self.to_device, self.to_host
        tick_s = self.tick_s
        faults = self.faults
        # A lossy line to the host puts fewer bytes on the wire than the device wrote: the device
        # cannot follow it past its own output.
        lossy = faults.drop_rate > 0.0 and faults.applies_to(Direction.TO_HOST)
        mangles = faults.mangles and faults.applies_to(Direction.TO_HOST)
        mangle, send = self.injector.mangle, to_host.send
        ran = 0
        while ran < n_ticks:
            t = self.ticks * tick_s
            sent = self.deliver(t) if to_device._segments else False
            self.rx_s = t
            n = n_ticks - ran
            if to_device._segments:
                first = to_device._segments[0][0]
                assert isinstance(first, float)
                n = min(n, self._ticks_before(first))
            if self.ticks < self._boot_tick:
                n = min(n, self._boot_tick - self.ticks)
                self.ticks += n
                ran += n
                continue
            if until_output and sent:
                n = 1
            got, pieces = device.run_ticks(n, self.ticks, tick_s, to_host, until_output or lossy)
            for tick, out in pieces:
                send(mangle(out, Direction.TO_HOST) if mangles else out, tick * tick_s)
            self.ticks += got
            ran += got
            if until_output and (sent or pieces):
                break
        return ran

    def _ticks_before(self, t_s: float) -> int:
        """How many ticks from now (at least 1) start before link time ``t_s``: the ticks that
        run before the one at whose start something arriving at ``t_s`` is delivered."""
        tick_s = self.tick_s
        j = max(self.ticks + 1, math.ceil(t_s / tick_s))
        while j * tick_s < t_s:
            j += 1
        while j - 1 > self.ticks and (j - 1) * tick_s >= t_s:
            j -= 1
        return j - self.ticks

    def advance_to(self, t_s: float) -> int:
        """Advance until link time reaches ``t_s``; returns the number of ticks run."""
        n = max(0, math.floor(t_s / self.tick_s + 1e-9) - self.ticks)
        if n:
            self.advance(n)
        return n

    def next_output_s(self) -> float | None:
        """Link time of the next tick that sends something, as far as the device knows (its
        next telemetry frame, an event waiting for room, its watchdog's trip; a device that
        cannot say may send at any tick); None if it plans nothing."""
        if self.ticks < self._boot_tick:
            return self._boot_tick * self.tick_s
        plan = getattr(self.device, "ticks_to_output", None)
        if plan is None:
            return self.now_s
        k = plan()
        return None if k is None else (self.ticks + k) * self.tick_s

    def input_horizon_s(self, t_s: float) -> float:
        """Up to when every host byte is known at link time ``t_s``: a byte the host writes from
        now on arrives later than that (the wire is first in, first out), so the device may run
        ticks that start before it without waiting for the wall clock."""
        return self.to_device.earliest_new_arrival_s(t_s)

    def host_available(self) -> int:
        """Bytes that have reached the host by now."""
        self._check()
        return self.to_host.ready(self.now_s)

    def host_read(self, max_n: int | None = None) -> bytes:
        """Take the bytes that have reached the host by now (at most ``max_n``)."""
        self._check()
        return self.host_take(self.now_s, max_n)

    def host_take(self, t_s: float, max_n: int | None = None) -> bytes:
        """Take the bytes that have reached the host by link time ``t_s`` (at most ``max_n``)."""
        data = self.to_host.take(t_s, max_n)
        due = self.answer_due_s
        if due is not None and (due <= t_s or not self.to_host._segments):
            self.answer_due_s = None
        return data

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
        after = self.faults.disconnect_after_s
        if after is not None:
            # not past the pulled cable: host_available() raises at the first tick after it
            limit_ticks = min(limit_ticks, self.ticks + self._ticks_before(after))
        while self.host_available() < size and self.ticks < limit_ticks:
            nxt = self.to_host.next_arrival_s()
            if nxt is not None and self.to_host.pending >= size:
                # Bytes are in flight: jump straight to the tick where enough of them have arrived.
                need = nxt + (size - 1) * self.to_host.byte_s
                target = min(limit_ticks, max(self.ticks + 1, math.ceil(need / self.tick_s - 1e-9)))
                self.advance(target - self.ticks)
            else:
                # Nothing (or not enough) in flight: run until the device sends something.
                self.advance(limit_ticks - self.ticks, until_output=True)
        return self.host_read(size)


class RealTimeDriver:
    """Keeps a link's time at ``speed`` times the wall-clock time since :meth:`start`.

    :meth:`run` does the work that is due, in bounded slices; :meth:`next_wake` says when to call
    it again. When the device cannot keep up (a loaded machine, a ``speed`` beyond what it
    manages), device time *slips*: rather than trailing the clock further and further, which
    would leave the host's bytes waiting for a device that never gets to them, the driver lets
    the device go on from where it is, counts what it gave up (:attr:`slipped_s`), tells
    ``on_behind``, and the device stays answerable at whatever speed it manages.

    ``max_lag_s`` records the worst delay (in wall seconds) between when a tick was due and when
    it ran, which is how the benchmark tells whether the device keeps up.
    """

    def __init__(
        self,
        link: SimLink,
        speed: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
        *,
        on_behind: Callable[[float], None] | None = None,
    ) -> None:
        check_speed(speed)
        self.link = link
        self.speed = speed
        self.clock = clock
        self.on_behind = on_behind
        """Called with the device seconds given up each time device time slips."""
        self.t0 = clock()
        self.max_lag_s = 0.0
        self.slipped_s = 0.0
        """Device seconds given up so that the device stays answerable (0 while it keeps up)."""
        self.slips = 0
        self._tick_cost_s = 0.0  # wall time per tick of the last batch (0: none run yet)

    def start(self) -> None:
        """Let link time 0 be now."""
        self.t0 = self.clock() - self.link.now_s / self.speed

    def link_time(self, wall: float) -> float:
        """The link time that wall-clock time ``wall`` corresponds to."""
        return (wall - self.t0) * self.speed

    def wall_time(self, link_s: float) -> float:
        """The wall-clock time at which link time ``link_s`` is due."""
        return self.t0 + link_s / self.speed

    def input_s(self, wall: float) -> float:
        """The link time at which host bytes written at ``wall`` set off: the wall clock's, or the
        device's present when the device trails by more than :data:`LATE_INPUT_S`."""
        t = self.link_time(wall)
        now_s = self.link.now_s
        return now_s if t - now_s > LATE_INPUT_S * self.speed else t

    def device_now_s(self) -> float:
        """The present in link time: the wall clock's, but never beyond where the device is."""
        return min(self.link_time(self.clock()), self.link.now_s)

    def run(self) -> int:
        """Run the ticks that are due, deliver the bytes that have arrived; returns ticks run.

        A tick runs at its start, as the firmware's does: it reads the encoders, sends its
        telemetry and sets the motors for the period ahead. Ticks before the input horizon
        (:meth:`SimLink.input_horizon_s`, at most :data:`LOOKAHEAD_S` ahead) run early, so that
        the answer to a command in flight is ready when its last byte arrives. At most
        :data:`SLICE_WALL_S` of work per call.
        """
        link = self.link
        tick_s = link.tick_s
        start = self.clock()
        now = self.link_time(start)
        if (now - link.now_s) / self.speed > MAX_BEHIND_S:
            self._slip(now - link.now_s)
            now = link.now_s
        ahead = min(link.input_horizon_s(now), now + LOOKAHEAD_S)
        end = max(math.floor(now / tick_s + 1e-9) + 1, math.ceil(ahead / tick_s - 1e-9))
        ran = 0
        before = start
        while link.ticks < end:
            # as many ticks as the slice has room for at the cost of the last ones (2 at first)
            cost = self._tick_cost_s
            room = (SLICE_WALL_S - (before - start)) / cost if cost > 0.0 else 2.0
            n = min(end - link.ticks, max(1, int(room)))
            link.advance(n)
            ran += n
            after = self.clock()
            self._tick_cost_s = (after - before) / n
            before = after
            if after - start > SLICE_WALL_S:
                break
        if link.to_device._segments:
            link.deliver(link.now_s)
        if ran:
            lag = before - self.wall_time(link.now_s - tick_s)
            self.max_lag_s = max(self.max_lag_s, lag)
        return ran

    def _slip(self, behind_s: float) -> None:
        self.t0 += behind_s / self.speed
        # The host's bytes in flight were stamped on the old clock: they slip with it.
        self.link.to_device.shift_back(behind_s, not_before=self.link.rx_s)
        self.slipped_s += behind_s
        self.slips += 1
        fell_behind = getattr(self.link.device, "fell_behind", None)
        if fell_behind is not None:
            fell_behind(behind_s)  # the virtual device shows it in telemetry (CONTROL_OVERRUN)
        if self.on_behind is not None:
            self.on_behind(behind_s)

    def next_wake(self, period_s: float) -> float:
        """Wall-clock time of the next useful wake-up: output due, an answer arriving.

        Ticks run in batches, when the device has something for its reader: after the tick of
        its next planned output (:meth:`SimLink.next_output_s`: a telemetry frame, say), when
        the bytes on their way to the host have arrived, and at the latest every
        :data:`MAX_IDLE_S`; but not more often than every ``period_s`` of wall time (a batch's
        output waits at most that long). An answer the device has made wakes its reader when its
        last byte arrives, so a command's round trip is not stretched to the batch period; host
        bytes wake the reader in any case, which runs the device up to them first.
        """
        now = self.clock()
        link = self.link
        due = self.wall_time(link.now_s)
        if due <= now - period_s:
            return now  # behind: no sleep
        wanted = now + MAX_IDLE_S
        output = link.next_output_s()
        if output is not None:
            wanted = min(wanted, self.wall_time(output + link.tick_s))  # once its tick has run
        arrival = link.to_host.last_arrival_s()
        if arrival is not None:
            wanted = min(wanted, self.wall_time(arrival))
        wake = max(now + period_s, due, wanted)
        answer = link.answer_due_s
        if answer is not None:
            wake = min(wake, self.wall_time(answer))
        frame = link.to_device.next_delimiter_s()
        if frame is not None:
            # Early enough that the ticks before the frame's end can run ahead (LOOKAHEAD_S).
            wake = min(wake, self.wall_time(frame - LOOKAHEAD_S))
        return wake


def check_speed(speed: float) -> None:
    """Refuse a ``speed`` that is not a positive number up to :data:`MAX_SPEED`."""
    if not (math.isfinite(speed) and 0.0 < speed <= MAX_SPEED):
        raise UsageError(
            f"speed must be a positive number up to {MAX_SPEED:g}, got {speed!r} (the virtual "
            "device manages tens of times real time flat out; a faster request runs flat out)"
        )
