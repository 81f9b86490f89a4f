"""An independent, deliberately naive model of the wire protocol for the tests.

Nothing here imports the codec under test: the CRC is the bit-by-bit shift register of the
definition, COBS the textbook byte loop, the header is written byte by byte and the payload sizes
are copied from the tables of docs/protocol.md. The tests compare the codecs against this model so
that the codecs are not only checked against themselves.
"""

from __future__ import annotations

from collections import Counter

# Payload sizes per type, transcribed from docs/protocol.md section 4.
PAYLOAD_SIZES: dict[int, int] = {
    0x01: 6,
    0x02: 0,
    0x03: 9,
    0x04: 9,
    0x05: 0,
    0x06: 0,
    0x07: 0,
    0x08: 17,
    0x09: 3,
    0x0A: 1,
    0x0B: 2,
    0x0C: 8,
    0x0D: 52,
    0x0E: 1,
    0x0F: 3,
    0x10: 0,
    0x11: 54,
    0x12: 0,
    0x40: 31,
    0x41: 8,
    0x42: 8,
    0x43: 48,
    0x44: 8,
    0x45: 56,
    0x70: 52,
}


def ref_crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE, one bit at a time."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def ref_cobs_encode(data: bytes) -> bytes:
    """COBS, the textbook byte loop (data shorter than 254 bytes)."""
    assert len(data) < 254
    out = bytearray([0])
    code_at = 0
    for byte in data:
        if byte == 0:
            out[code_at] = len(out) - code_at
            code_at = len(out)
            out.append(0)
        else:
            out.append(byte)
    out[code_at] = len(out) - code_at
    return bytes(out)


def ref_cobs_decode(data: bytes) -> bytes | None:
    """The inverse of :func:`ref_cobs_encode`, or None if ``data`` is not valid COBS."""
    out = bytearray()
    i = 0
    while i < len(data):
        code = data[i]
        if code == 0 or i + code > len(data):
            return None
        for k in range(1, code):
            if data[i + k] == 0:
                return None
            out.append(data[i + k])
        i += code
        if i < len(data) and code != 0xFF:
            out.append(0)
    return bytes(out)


def ref_raw(type_id: int, flags: int, seq: int, payload: bytes) -> bytes:
    """Header, payload and little-endian CRC, written byte by byte."""
    body = bytes([type_id, flags, seq & 0xFF, seq >> 8]) + payload
    crc = ref_crc16(body)
    return body + bytes([crc & 0xFF, crc >> 8])


def ref_frame(type_id: int, flags: int, seq: int, payload: bytes) -> bytes:
    """A whole frame on the wire, delimiter included."""
    return ref_cobs_encode(ref_raw(type_id, flags, seq, payload)) + b"\0"


RefFrame = tuple[int, int, int, bytes]
"""(type, seq, flags, payload bytes) of a frame the model accepts."""


def ref_classify(segment: bytes) -> RefFrame | str:
    """The bytes between two delimiters: the frame they carry or the spec's drop cause."""
    if len(segment) > 63:
        return "length"
    raw = ref_cobs_decode(segment)
    if raw is None:
        return "cobs"
    if not 6 <= len(raw) <= 62:
        return "length"
    if ref_crc16(raw[:-2]) != raw[-2] + 256 * raw[-1]:
        return "crc"
    if raw[0] not in PAYLOAD_SIZES:
        return "unknown_type"
    if len(raw) - 6 != PAYLOAD_SIZES[raw[0]]:
        return "length"
    return (raw[0], raw[2] + 256 * raw[3], raw[1], raw[4:-2])


def ref_decode_stream(data: bytes) -> tuple[list[RefFrame], Counter[str]]:
    """Every frame of a whole stream and the drop counts per cause (an unfinished tail counts as
    ``length`` only if it is already longer than 63 bytes, as a streaming receiver sees it)."""
    frames: list[RefFrame] = []
    counts: Counter[str] = Counter()
    segment = bytearray()
    for byte in data:
        if byte != 0:
            segment.append(byte)
            continue
        if segment:
            result = ref_classify(bytes(segment))
            if isinstance(result, str):
                counts[result] += 1
            else:
                frames.append(result)
        segment.clear()
    if len(segment) > 63:
        counts["length"] += 1
    return frames, counts
