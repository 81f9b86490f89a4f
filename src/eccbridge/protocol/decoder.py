"""The stream decoder: arbitrary chunks of received bytes in, valid frames out (spec §1).

It never raises on bad input. Whatever lies between two delimiters is one frame candidate; a bad
one is dropped and counted by cause in :attr:`StreamDecoder.stats`, and decoding resumes after the
delimiter. A run of more than 63 bytes without a delimiter is counted once (``length``) and
discarded up to the next 0x00, so the buffer never grows beyond one frame.

The per-frame path is inlined (no call per frame beyond the message's own ``unpack``) because it
is the host's hot loop at high telemetry rates; it mirrors :func:`~.framing.decode_segment`.
"""

from __future__ import annotations

import functools
from binascii import crc_hqx
from dataclasses import dataclass

from eccbridge.protocol.framing import MAX_ENCODED, MIN_RAW, DropCause, Frame
from eccbridge.protocol.messages import SPEC_BY_TYPE

# type byte -> (type, payload size, values -> message, unpack_from)
_TABLE = {t: (s.type, s.size, s.build, s.struct.unpack_from) for t, s in SPEC_BY_TYPE.items()}
# Frame(...) runs the NamedTuple's Python-level __new__; tuple.__new__ builds the same object in C.
_new_frame = functools.partial(tuple.__new__, Frame)


@dataclass
class DecoderStats:
    """Counters of a :class:`StreamDecoder`: frames decoded and frames dropped per cause."""

    ok: int = 0
    crc: int = 0
    cobs: int = 0
    length: int = 0
    unknown_type: int = 0

    @property
    def dropped(self) -> int:
        """All frames dropped, whatever the cause (what TELEMETRY.rx_errors counts)."""
        return self.crc + self.cobs + self.length + self.unknown_type

    def count(self, cause: DropCause) -> int:
        """The counter of one drop cause."""
        value: int = getattr(self, cause.value)
        return value


class StreamDecoder:
    """Incremental decoder of a byte stream; frames may be split across chunks anywhere."""

    def __init__(self) -> None:
        self.stats = DecoderStats()
        self._tail = b""
        self._discarding = False

    def reset(self) -> None:
        """Forget any partial frame (e.g. after reopening the port); the counters stay."""
        self._tail = b""
        self._discarding = False

    def feed(self, chunk: bytes | bytearray | memoryview) -> list[Frame]:
        """Decode ``chunk`` and return the frames it completed, in order."""
        parts = (self._tail + chunk).split(b"\0")
        tail = parts.pop()
        stats = self.stats
        if self._discarding:
            if parts:
                # The rest of the overlong frame, already counted when it overflowed.
                parts[0] = b""
                self._discarding = False
            else:
                tail = b""
        if len(tail) > MAX_ENCODED:
            stats.length += 1
            self._discarding = True
            tail = b""
        self._tail = tail

        out: list[Frame] = []
        append = out.append
        table = _TABLE
        new_frame = _new_frame
        for seg in parts:
            n = len(seg)
            if n == 0:
                continue
            if n > MAX_ENCODED:
                stats.length += 1
                continue
            # buf is the raw frame at offset 1: the segment itself when it is one block (no zero
            # in the raw frame), else a copy with the code bytes of the later blocks zeroed.
            i = seg[0]
            if i == n:
                buf: bytes | bytearray = seg
            else:
                buf = bytearray(seg)
                while i < n:
                    code = seg[i]
                    buf[i] = 0
                    i += code
                if i != n:
                    stats.cobs += 1
                    continue
            if n <= MIN_RAW:
                stats.length += 1
                continue
            if crc_hqx(buf[1:-2], 0xFFFF) != buf[-2] | (buf[-1] << 8):
                stats.crc += 1
                continue
            entry = table.get(buf[1])
            if entry is None:
                stats.unknown_type += 1
                continue
            if n - 1 - MIN_RAW != entry[1]:
                stats.length += 1
                continue
            msg = entry[2](entry[3](buf, 5))
            append(new_frame((entry[0], buf[3] | (buf[4] << 8), buf[2], msg)))
        stats.ok += len(out)
        return out
