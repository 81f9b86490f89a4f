"""The sync output's pattern (spec §3.1), as a host computes it.

The device reports every edge of its sync output (``EVENT(SYNC_EDGE)``); these functions give
what the spec defines besides: the LED's level after an edge, and the intervals the device draws
from a seed. A tracker uses them to place an edge whose EVENT was lost, and tests and the
simulated camera to know the pattern without a device. Independent of the firmware's code and its
Python port, which the conformance suite checks against them.
"""

from __future__ import annotations

from collections.abc import Iterator

from eccbridge.protocol.limits import SYNC_BOOT_STATE, SYNC_MIN_TICKS, SYNC_SPAN_MASK

__all__ = ["SYNC_BOOT_STATE", "edge_level", "sync_intervals", "xorshift16"]


def xorshift16(x: int) -> int:
    """The generator's next state: ``x ^= x << 7; x ^= x >> 9; x ^= x << 8`` on 16 bits."""
    x ^= (x << 7) & 0xFFFF
    x ^= x >> 9
    x ^= (x << 8) & 0xFFFF
    return x


def sync_intervals(state: int, count: int | None = None) -> Iterator[int]:
    """The intervals between successive edges, in control ticks, from generator ``state``.

    ``state`` is the seed of ``SET_SYNC`` (or :data:`SYNC_BOOT_STATE` after boot); the first
    value is the interval from the first edge after enabling to the second. Endless unless
    ``count`` is given.
    """
    if not 0 < state <= 0xFFFF:
        raise ValueError(f"a generator state is 1..65535, not {state}")
    n = 0
    while count is None or n < count:
        state = xorshift16(state)
        yield SYNC_MIN_TICKS + (state & SYNC_SPAN_MASK)
        n += 1


def edge_level(index: int) -> bool:
    """The output's level after edge number ``index``: on after even numbers, off after odd."""
    return index % 2 == 0
