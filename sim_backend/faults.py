"""Line faults on demand: corrupt and lost bytes, latency, a stalled receive buffer, a pulled cable.

The host must survive a bad line without ever accepting a corrupt frame; the only way to show
that is to make the line bad on purpose, reproducibly. :class:`FaultConfig` names the faults,
:class:`FaultInjector` applies them to a byte stream with its own seeded random generator (so a
failing test replays exactly), and :class:`FaultyPort` wraps *any* pyserial-like port with the
same faults in wall-clock time, for transports that are not the in-process link (the firmware in
simavr, a real board). The simulated link (:mod:`sim_backend.transports.link`) uses the injector
directly in device time, which keeps lockstep runs deterministic.

The receive-buffer overflow is not a property of the wire but of the AVR: bytes that arrive while
its 64-byte buffer is full are lost. ``rx_drain_ms`` therefore configures the virtual device
(how often its main loop empties that buffer); it lives here because it is asked for as a fault.
"""

from __future__ import annotations

import math
import random
import time
from collections import deque
from dataclasses import dataclass, field
from enum import Enum
from typing import Protocol

import serial

from eccbridge.errors import UsageError


class Direction(Enum):
    """Which way a byte travels."""

    TO_DEVICE = "to_device"
    TO_HOST = "to_host"


FAULT_DIRECTIONS = ("both", "to_device", "to_host")


@dataclass(frozen=True, slots=True)
class FaultConfig:
    """The faults of one line. All default to a perfect line.

    ``corrupt_rate`` and ``drop_rate`` are per-byte probabilities, applied to the directions named
    by ``fault_dir``. ``latency_s`` delays every byte in each direction by that much.
    ``disconnect_after_s`` pulls the cable that long after opening: reads and writes then raise
    :class:`serial.SerialException`. ``rx_drain_ms`` > 0 makes the device's main loop empty its
    64-byte receive buffer only that often, so bursts overflow it as on the AVR.
    """

    corrupt_rate: float = 0.0
    drop_rate: float = 0.0
    latency_s: float = 0.0
    disconnect_after_s: float | None = None
    rx_drain_ms: float = 0.0
    fault_dir: str = "both"
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("corrupt_rate", "drop_rate"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not 0.0 <= value <= 1.0:
                raise UsageError(f"{name} must be a probability in [0, 1], got {value!r}")
        if not math.isfinite(self.latency_s) or self.latency_s < 0.0:
            raise UsageError(f"latency_s must be >= 0, got {self.latency_s!r}")
        if not math.isfinite(self.rx_drain_ms) or self.rx_drain_ms < 0.0:
            raise UsageError(f"rx_drain_ms must be >= 0, got {self.rx_drain_ms!r}")
        if self.disconnect_after_s is not None and (
            not math.isfinite(self.disconnect_after_s) or self.disconnect_after_s < 0.0
        ):
            raise UsageError(f"disconnect_after_s must be >= 0, got {self.disconnect_after_s!r}")
        if self.fault_dir not in FAULT_DIRECTIONS:
            raise UsageError(
                f"fault_dir must be one of {', '.join(FAULT_DIRECTIONS)}, got {self.fault_dir!r}"
            )

    @property
    def mangles(self) -> bool:
        """Whether bytes may be altered or lost on the wire."""
        return self.corrupt_rate > 0.0 or self.drop_rate > 0.0

    def applies_to(self, direction: Direction) -> bool:
        """Whether corruption and drops apply to ``direction``."""
        return self.fault_dir == "both" or self.fault_dir == direction.value


@dataclass(slots=True)
class FaultCounters:
    """What the injector did, per direction, so tests can compare with what the receiver counted."""

    corrupted: dict[Direction, int] = field(default_factory=lambda: dict.fromkeys(Direction, 0))
    dropped: dict[Direction, int] = field(default_factory=lambda: dict.fromkeys(Direction, 0))


class FaultInjector:
    """Applies a :class:`FaultConfig`'s corruption and drops to byte strings, reproducibly.

    One generator serves both directions, seeded from the config, so the same sequence of calls
    always damages the same bytes.
    """

    def __init__(self, config: FaultConfig) -> None:
        self.config = config
        self.counters = FaultCounters()
        self._rng = random.Random(config.seed)

    def mangle(self, data: bytes, direction: Direction) -> bytes:
        """``data`` as it leaves the wire: some bytes dropped, some replaced by another value."""
        cfg = self.config
        if not data or not cfg.mangles or not cfg.applies_to(direction):
            return data
        rnd = self._rng.random
        out = bytearray()
        p_drop, p_corrupt = cfg.drop_rate, cfg.corrupt_rate
        for byte in data:
            if p_drop and rnd() < p_drop:
                self.counters.dropped[direction] += 1
                continue
            if p_corrupt and rnd() < p_corrupt:
                # XOR with a non-zero value: the byte always changes (a noise burst on the line).
                byte ^= self._rng.randrange(1, 256)
                self.counters.corrupted[direction] += 1
            out.append(byte)
        return bytes(out)

    def disconnected(self, t_s: float) -> bool:
        """Whether the cable is pulled at ``t_s`` seconds after opening."""
        after = self.config.disconnect_after_s
        return after is not None and t_s >= after


class SerialLike(Protocol):
    """The part of a pyserial port that :class:`FaultyPort` needs from the port it wraps."""

    timeout: float | None

    def read(self, size: int = 1) -> bytes: ...

    def write(self, data: bytes, /) -> int | None: ...

    def close(self) -> None: ...


class FaultyPort:
    """Any pyserial-like port seen through a faulty line, in wall-clock time.

    Corruption and drops apply as configured; latency delays the bytes *read* (the wrapper has no
    thread, so it cannot hold back what is written; use twice the one-way latency for a round
    trip); after ``disconnect_after_s`` every call raises :class:`serial.SerialException`. The
    wrapped port's ``timeout`` is used for reads, as pyserial does.
    """

    def __init__(
        self,
        port: SerialLike,
        config: FaultConfig,
        clock: Clock | None = None,
    ) -> None:
        self.port = port
        self.injector = FaultInjector(config)
        self._clock = clock or time.monotonic
        self._t0 = self._clock()
        self._held: deque[tuple[float, int]] = deque()

    @property
    def timeout(self) -> float | None:
        """The wrapped port's read timeout."""
        return self.port.timeout

    @timeout.setter
    def timeout(self, value: float | None) -> None:
        self.port.timeout = value

    def _check(self) -> None:
        if self.injector.disconnected(self._clock() - self._t0):
            raise serial.SerialException("simulated disconnect: the cable was pulled")

    def write(self, data: bytes) -> int:
        """Send ``data`` through the faults; returns ``len(data)`` as a port would."""
        self._check()
        self.port.write(self.injector.mangle(bytes(data), Direction.TO_DEVICE))
        return len(data)

    def read(self, size: int = 1) -> bytes:
        """Up to ``size`` bytes that have come through the faults and their latency."""
        self._check()
        latency = self.injector.config.latency_s
        timeout = self.port.timeout
        deadline = None if timeout is None else self._clock() + timeout
        out = bytearray()
        while True:
            now = self._clock()
            while self._held and len(out) < size and self._held[0][0] <= now:
                out.append(self._held.popleft()[1])
            if len(out) >= size:
                break
            if deadline is not None and now >= deadline:
                break
            wait = None if deadline is None else deadline - now
            if self._held:
                due = self._held[0][0] - now
                wait = due if wait is None else min(wait, due)
            saved = self.port.timeout
            self.port.timeout = wait
            try:
                chunk = self.port.read(max(1, size - len(out)))
            finally:
                self.port.timeout = saved
            self._check()
            arrived = self._clock() + latency
            for byte in self.injector.mangle(chunk, Direction.TO_HOST):
                self._held.append((arrived, byte))
        return bytes(out)

    def close(self) -> None:
        """Close the wrapped port."""
        self.port.close()


class Clock(Protocol):
    """A monotonic clock in seconds (injectable for tests)."""

    def __call__(self) -> float: ...
