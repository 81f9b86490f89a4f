"""Consistent Overhead Byte Stuffing (Cheshire and Baker, 1999), general form.

The framing only ever stuffs blocks shorter than 254 bytes, where COBS adds exactly one byte; these
functions also handle longer input (the 0xFF code that implies no zero) so that they are a correct
reference implementation of the algorithm. The stream decoder has its own inlined fast path.
"""

from __future__ import annotations


class CobsError(ValueError):
    """The bytes are not a valid COBS encoding (a zero byte, or a code pointing past the end)."""


def cobs_encode(data: bytes | bytearray | memoryview) -> bytes:
    """COBS-encode ``data``; the result contains no zero byte and no delimiter is appended."""
    out = bytearray()
    for part in bytes(data).split(b"\0"):
        # A zero-free run longer than 254 bytes is cut into 0xFF blocks that imply no zero.
        while len(part) >= 254:
            out.append(0xFF)
            out += part[:254]
            part = part[254:]
        out.append(len(part) + 1)
        out += part
    return bytes(out)


def cobs_decode(data: bytes | bytearray | memoryview) -> bytes:
    """Decode one COBS block (without its delimiter); raises :class:`CobsError` if invalid."""
    src = bytes(data)
    n = len(src)
    out = bytearray()
    i = 0
    while i < n:
        code = src[i]
        end = i + code
        if code == 0 or end > n:
            raise CobsError(f"COBS code {code} at offset {i} points past the end ({n} bytes)")
        block = src[i + 1 : end]
        if 0 in block:
            raise CobsError("zero byte inside a COBS block")
        out += block
        i = end
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)
