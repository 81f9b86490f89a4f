"""``protocol.h`` / ``protocol.cpp``: the frame codec, as far as the port needs its own.

The port encodes and decodes with :mod:`eccbridge.protocol`, the host's codec, which the golden
vectors check against the sketch's C++ codec byte for byte (``tests/test_protocol_cpp.py``); its
constants are the generated :mod:`.protocol_defs`. What ``protocol.h`` adds on top is here.
"""

from __future__ import annotations

from eccbridge.protocol import Message, encode

from .protocol_defs import PROTO_MIN_RAW

__all__ = ["Message", "encode", "wire_size"]


def wire_size(payload: int) -> int:
    """``proto_wire_size``: bytes on the wire of a frame with that payload (COBS + delimiter)."""
    return payload + PROTO_MIN_RAW + 2
