"""``safety.h``: the host watchdog and the emergency-stop latch (spec §3)."""

from __future__ import annotations

from .config_defaults import WATCHDOG_MS


class HostWatchdog:
    """``HostWatchdog``: armed by the first valid frame; trips once per silence, at a tick."""

    __slots__ = ("armed", "last_us", "timeout_us", "tripped")

    def __init__(self, timeout_ms: int = WATCHDOG_MS) -> None:
        self.timeout_us = timeout_ms * 1000
        self.last_us = 0
        self.armed = False
        self.tripped = False

    def set_timeout(self, timeout_ms: int) -> None:
        """SET_WATCHDOG (validated by the caller)."""
        self.timeout_us = timeout_ms * 1000

    def timeout_ms(self) -> int:
        """The timeout as HELLO_REPLY reports it."""
        return self.timeout_us // 1000

    def feed(self, now_us: int) -> None:
        """A valid frame arrived."""
        self.last_us = now_us
        self.armed = True
        self.tripped = False

    def check(self, now_us: int) -> bool:
        """True exactly once, at the tick that trips it."""
        if not self.armed or self.tripped:
            return False
        if ((now_us - self.last_us) & 0xFFFF_FFFF) >= self.timeout_us:
            self.tripped = True
            return True
        return False


class EstopLatch:
    """``EstopLatch``: set by the receive interrupt or the parser, released by CLEAR_ESTOP."""

    __slots__ = ("acknowledged", "latched")

    def __init__(self) -> None:
        self.latched = False
        self.acknowledged = False

    def trigger(self) -> None:
        """Latch (``trigger`` and ``trigger_isr``)."""
        self.latched = True

    def take_new(self) -> bool:
        """True once per latch: the main loop's bookkeeping is due."""
        if self.latched and not self.acknowledged:
            self.acknowledged = True
            return True
        return False

    def clear(self) -> bool:
        """Release; returns whether it was latched."""
        was = self.latched
        self.latched = False
        self.acknowledged = False
        return was
