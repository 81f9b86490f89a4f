"""``encoders.h`` / ``encoders.cpp``: the counts the sketch reads, with the settings' polarity.

The interrupts count the wiring's edges; ``encoders_read`` adds the edges since the last read to
the raw counts, subtracted for a wheel whose ``enc*_reverse`` setting is 1. The virtual device's
encoders give the wiring's counts (of the true angle); this is the fold.
"""

from __future__ import annotations

from .control import wrap_i32

_I32_MIN, _I32_MAX = -(2**31), 2**31 - 1


class Encoders:
    """The 32-bit raw counts (``g_raw``) and the wiring's counts they were last folded from."""

    __slots__ = ("_wiring", "raw")

    def __init__(self, wiring: tuple[int, int]) -> None:
        """``encoders_init``, the raw counts starting where the wiring's are."""
        self._wiring = wiring
        self.raw = (wrap_i32(wiring[0]), wrap_i32(wiring[1]))

    def read(self, wiring: tuple[int, int], reverse: tuple[bool, bool]) -> tuple[int, int]:
        """``encoders_read``: the raw counts for the wiring's counts now (it runs every tick,
        so both wheels are written out and wrapped to int32 only when they left the range)."""
        (w0, w1), (p0, p1), (r0, r1) = wiring, self._wiring, self.raw
        r0 = r0 - (w0 - p0) if reverse[0] else r0 + (w0 - p0)
        r1 = r1 - (w1 - p1) if reverse[1] else r1 + (w1 - p1)
        if not (_I32_MIN <= r0 <= _I32_MAX and _I32_MIN <= r1 <= _I32_MAX):
            r0, r1 = wrap_i32(r0), wrap_i32(r1)
        self._wiring = wiring
        self.raw = (r0, r1)
        return self.raw
