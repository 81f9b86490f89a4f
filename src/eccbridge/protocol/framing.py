"""Frames: header + payload + CRC, COBS-stuffed and delimited by 0x00 (spec §1).

:func:`encode` turns a message into the exact bytes to write to the port. :func:`decode` is the
strict single-frame decoder (it raises :class:`FrameError` with the drop cause); the stream decoder
of :mod:`eccbridge.protocol.decoder` applies the same checks in the same order without raising.
"""

from __future__ import annotations

import struct
from binascii import crc_hqx
from enum import StrEnum
from typing import NamedTuple

from eccbridge.protocol.messages import SPEC_BY_CLASS, SPEC_BY_TYPE, Message, MsgType

HEADER_SIZE = 4
CRC_SIZE = 2
MIN_RAW = HEADER_SIZE + CRC_SIZE
MAX_PAYLOAD = 56
MAX_RAW = MIN_RAW + MAX_PAYLOAD
MAX_ENCODED = MAX_RAW + 1
"""The longest COBS-stuffed frame, delimiter excluded; a longer run is dropped (``length``)."""
MAX_FRAME = MAX_ENCODED + 1
"""The longest frame on the wire, delimiter included: 64 bytes."""

_HEADER = struct.Struct("<BBH")


class DropCause(StrEnum):
    """Why a received frame was dropped; the values are the counter names of the spec."""

    CRC = "crc"
    COBS = "cobs"
    LENGTH = "length"
    UNKNOWN_TYPE = "unknown_type"


class FrameError(ValueError):
    """A frame that :func:`decode` rejects; ``cause`` says why."""

    def __init__(self, cause: DropCause, message: str) -> None:
        super().__init__(f"{cause.value}: {message}")
        self.cause = cause


class Frame(NamedTuple):
    """One valid received frame: the header fields and the typed message."""

    type: MsgType
    seq: int
    flags: int
    msg: Message


def wire_size(payload_size: int) -> int:
    """Bytes on the wire of a frame with that payload size (COBS and delimiter add 2)."""
    return payload_size + MIN_RAW + 2


def stuff(raw: bytes) -> bytes:
    """COBS-encode a raw frame (< 254 bytes, so no 0xFF blocks) and append the delimiter."""
    return b"".join(bytes((len(part) + 1,)) + part for part in raw.split(b"\0")) + b"\0"


def encode_raw(type_id: int, seq: int, flags: int, payload: bytes) -> bytes:
    """The whole frame for arbitrary header fields and payload bytes.

    Unlike :func:`encode` it does not check the payload against the type, so tests can build
    frames of unknown types or wrong lengths; the payload must still leave the raw frame under 254
    bytes.
    """
    if len(payload) > 247:
        raise ValueError(f"payload of {len(payload)} bytes is too long to stuff in one COBS block")
    body = _HEADER.pack(type_id, flags, seq) + payload
    crc = crc_hqx(body, 0xFFFF)
    return stuff(body + bytes((crc & 0xFF, crc >> 8)))


def encode(msg: Message, seq: int, flags: int = 0) -> bytes:
    """The frame carrying ``msg`` under header ``seq``/``flags``, trailing 0x00 included.

    Raises :class:`ValueError` if a field is out of range for its wire type (e.g. a u8 of 256, a
    float too large for f32). NaN and infinities are encoded as IEEE binary32 like any float.
    """
    spec = SPEC_BY_CLASS.get(type(msg))
    if spec is None:
        raise TypeError(f"not a protocol message: {type(msg).__name__}")
    try:
        body = _HEADER.pack(spec.type.value, flags, seq) + spec.pack(msg)
    except (struct.error, OverflowError) as exc:
        raise ValueError(f"cannot encode {spec.name} {msg!r}: {exc}") from exc
    crc = crc_hqx(body, 0xFFFF)
    return stuff(body + bytes((crc & 0xFF, crc >> 8)))


def decode_segment(seg: bytes) -> Frame | DropCause:
    """Decode the bytes between two delimiters (non-empty, no zero byte) to a frame or a cause.

    The checks run in the order of spec §1: encoded length, COBS, decoded length, CRC, type,
    payload length for the type.
    """
    n = len(seg)
    if n > MAX_ENCODED:
        return DropCause.LENGTH
    # With at most 63 bytes no 0xFF code can be valid, so each code byte after the first stands
    # for a zero of the raw frame: zero them in place and read the raw frame at offset 1.
    i = seg[0]
    if i == n:
        buf: bytes | bytearray = seg
    else:
        buf = bytearray(seg)
        while i < n:
            code = seg[i]
            if code == 0:
                return DropCause.COBS
            buf[i] = 0
            i += code
        if i != n:
            return DropCause.COBS
    if n <= MIN_RAW:
        return DropCause.LENGTH
    if crc_hqx(buf[1:-2], 0xFFFF) != buf[-2] | (buf[-1] << 8):
        return DropCause.CRC
    spec = SPEC_BY_TYPE.get(buf[1])
    if spec is None:
        return DropCause.UNKNOWN_TYPE
    if n - 1 - MIN_RAW != spec.size:
        return DropCause.LENGTH
    return Frame(spec.type, buf[3] | (buf[4] << 8), buf[2], spec.unpack(buf, 5))


def decode(frame: bytes | bytearray | memoryview) -> Frame:
    """Decode exactly one frame (its trailing 0x00 optional); raises :class:`FrameError`."""
    data = bytes(frame)
    if data.endswith(b"\0"):
        data = data[:-1]
    if not data:
        raise FrameError(DropCause.LENGTH, "empty frame")
    if 0 in data:
        raise FrameError(DropCause.COBS, "zero byte inside the frame")
    result = decode_segment(data)
    if isinstance(result, DropCause):
        raise FrameError(result, f"bad frame {bytes(frame).hex()}")
    return result
