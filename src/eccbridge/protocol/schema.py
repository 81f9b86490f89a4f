"""Protocol version and schema hash (spec §3 and §7).

The schema text lists every message type with its fields in payload order; its CRC-32 goes into
``HELLO`` and ``HELLO_REPLY`` so that a host and a device built from different message tables
refuse each other even when they claim the same version. :data:`SCHEMA_HASH` is pinned (the C++
codec has the same literal); the tests recompute it from :data:`~.messages.MESSAGES` and from the
tables of ``docs/protocol.md``.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterable

from eccbridge.protocol.messages import MESSAGES

PROTOCOL_VERSION = 2
SCHEMA_HASH = 0x2224BC3E


def schema_line(type_id: int, name: str, fields: Iterable[tuple[str, str]]) -> str:
    """One line of the canonical schema text, with its ``\\n``."""
    parts = [f"0x{type_id:02X}", name, *(f"{field}:{ftype}" for field, ftype in fields)]
    return " ".join(parts) + "\n"


def schema_text() -> str:
    """The canonical schema text of the message definitions of this package."""
    return "".join(schema_line(s.type.value, s.name, s.fields) for s in MESSAGES)


def schema_hash(text: str | None = None) -> int:
    """CRC-32 (ISO-HDLC) of ``text``, by default of :func:`schema_text`."""
    return zlib.crc32((schema_text() if text is None else text).encode("ascii"))
