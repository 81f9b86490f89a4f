"""``sync.h`` / ``sync.cpp``: the sync output's pattern (spec §3.1).

An LED for the camera, switched at the start of control ticks: the sketch writes :attr:`out` to
the pin first thing in each tick, then :meth:`SyncOutput.tick` (from the device's tick) reports
the edge that write made and decides the next tick's level.
"""

from __future__ import annotations

from .protocol_defs import EV_SYNC_EDGE, SYNC_BOOT_STATE, SYNC_MIN_TICKS, SYNC_SPAN_MASK
from .report import EventQueue


def sync_next_state(x: int) -> int:
    """``sync_next_state``: xorshift16 (period 65535)."""
    x ^= (x << 7) & 0xFFFF
    x ^= x >> 9
    return x ^ ((x << 8) & 0xFFFF)


class SyncOutput:
    """``SyncOutput``: the generator's state, the countdown to the next edge, the levels."""

    __slots__ = ("countdown", "edges", "out", "pin", "state")

    def __init__(self) -> None:
        self.state = SYNC_BOOT_STATE
        self.countdown = 0
        """Ticks until the next edge is decided; 0 = stopped."""
        self.edges = 0
        """Number of the next edge (``EVENT(SYNC_EDGE).detail``), from 0 at boot, u16."""
        self.out = 0
        """Level for the pin from the start of the next tick on."""
        self.pin = 0
        """Level written at the start of the current tick."""

    def enable(self, seed: int) -> None:
        """SET_SYNC(1, seed): start if stopped; a seed other than 0 replaces the state."""
        if seed != 0:
            self.state = seed
        if self.countdown == 0:
            self.countdown = 1

    def disable(self) -> None:
        """SET_SYNC(0): off from the next tick on."""
        self.countdown = 0
        self.out = 0

    def tick(self, t_us: int, q: EventQueue) -> None:
        """A control tick after the pin was written: report its edge, decide the next level."""
        if self.out != self.pin:
            self.pin = self.out
            q.push(t_us, EV_SYNC_EDGE, 0, self.edges)
            self.edges = (self.edges + 1) & 0xFFFF
        if self.countdown != 0:
            self.countdown -= 1
            if self.countdown == 0:
                self.out ^= 1
                self.state = sync_next_state(self.state)
                self.countdown = SYNC_MIN_TICKS + (self.state & SYNC_SPAN_MASK)
