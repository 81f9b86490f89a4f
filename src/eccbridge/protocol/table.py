"""The one table of the protocol: every message, enum, error code and limit, as data.

``docs/protocol.md`` is the normative text; this module is its machine-readable form, checked
against the document by ``tests/test_protocol_schema.py``. :mod:`eccbridge.protocol.codegen`
writes from it (and from :mod:`.firmware_options`) the firmware's ``protocol_defs.h`` (enums,
sizes, offsets, structs and ``static_assert`` s on every payload layout), its message codec
``protocol_messages.cpp``, its ``config_defaults.h``, and the constants of the Python port of the
firmware (``sim_backend/device/firmware/protocol_defs.py`` and ``config_defaults.py``);
``tests/test_protocol_codegen.py`` fails when a generated file is stale.

The messages themselves are declared once, as the typed classes of :mod:`.messages`; this table
adds what C needs to spell them: each enum's prefix and type.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum, IntFlag

from eccbridge.protocol import framing, limits
from eccbridge.protocol.messages import (
    MESSAGES,
    PROFILE_DATA_POINTS,
    Board,
    Capability,
    ErrorCode,
    EventCode,
    HeaderFlag,
    MessageSpec,
    MsgType,
    ProfileKind,
    ProfileOption,
    SettingsStatus,
    TelemetryFlag,
    WheelMask,
    WheelMode,
)
from eccbridge.protocol.schema import PROTOCOL_VERSION, SCHEMA_HASH


@dataclass(frozen=True)
class EnumSpec:
    """An enum of the spec and its C spelling.

    An ``IntEnum`` becomes a C ``enum`` named ``cname``; an ``IntFlag`` (bit masks, which need a
    type) becomes ``static const`` constants of wire type ``wtype``. Members are spelled
    ``prefix + name`` in C and in the port; ``hex_digits`` > 0 writes values in hex.
    """

    enum: type[IntEnum] | type[IntFlag]
    prefix: str
    wtype: str
    doc: str
    cname: str = ""
    hex_digits: int = 0

    def members(self) -> list[tuple[str, int]]:
        """(C name, value) of every member, in declaration order."""
        return [(self.prefix + str(m.name), int(m.value)) for m in self.enum.__members__.values()]


ENUMS: tuple[EnumSpec, ...] = (
    EnumSpec(MsgType, "MSG_", "u8", "Message types (header byte 0).", "ProtoType", 2),
    EnumSpec(HeaderFlag, "HF_", "u8", "Header flags bits.", hex_digits=2),
    EnumSpec(ErrorCode, "", "u8", "NACK.error codes (section 5).", "ProtoError"),
    EnumSpec(TelemetryFlag, "TF_", "u16", "TELEMETRY.flags bits.", hex_digits=4),
    EnumSpec(WheelMode, "MODE_", "u8", "TELEMETRY.mode0 / mode1.", "ProtoMode"),
    EnumSpec(EventCode, "EV_", "u8", "EVENT.event codes.", "ProtoEvent"),
    EnumSpec(Board, "BOARD_", "u8", "HELLO_REPLY.board ids.", "ProtoBoard"),
    EnumSpec(Capability, "CAP_", "u32", "HELLO_REPLY.capabilities bits.", hex_digits=8),
    EnumSpec(WheelMask, "MASK_", "u8", "Wheel mask bits (mask fields).", hex_digits=2),
    EnumSpec(ProfileKind, "PK_", "u8", "PROFILE_BEGIN.kind (section 4.1).", "ProtoProfileKind"),
    EnumSpec(ProfileOption, "PO_", "u8", "PROFILE_BEGIN.options bits.", hex_digits=2),
    EnumSpec(SettingsStatus, "SETTINGS_", "u8", "HELLO_REPLY.settings.", "ProtoSettingsStatus"),
)


@dataclass(frozen=True)
class Limit:
    """A named number of the spec: a size, a version, a range bound."""

    name: str
    value: int
    wtype: str
    doc: str
    hex_digits: int = 0


LIMITS: tuple[Limit, ...] = (
    Limit("PROTOCOL_VERSION", PROTOCOL_VERSION, "u16", "HELLO.protocol_version of this table."),
    Limit("SCHEMA_HASH", SCHEMA_HASH, "u32", "CRC-32 of the schema text (section 7).", 8),
    Limit("PROTO_HEADER_SIZE", framing.HEADER_SIZE, "u8", "type, flags, seq (u16)"),
    Limit("PROTO_CRC_SIZE", framing.CRC_SIZE, "u8", "CRC-16, little-endian"),
    Limit("PROTO_MIN_RAW", framing.MIN_RAW, "u8", "header + CRC, empty payload"),
    Limit("PROTO_MAX_PAYLOAD", framing.MAX_PAYLOAD, "u8", "largest payload of any type"),
    Limit("PROTO_MAX_RAW", framing.MAX_RAW, "u8", "header + payload + CRC, before COBS"),
    Limit("PROTO_MAX_ENCODED", framing.MAX_ENCODED, "u8", "COBS(raw), without the delimiter"),
    Limit("PROTO_MAX_FRAME", framing.MAX_FRAME, "u8", "on the wire, delimiter included"),
    Limit("PROFILE_DATA_POINTS", PROFILE_DATA_POINTS, "u8", "point slots per PROFILE_DATA"),
    Limit("WATCHDOG_MIN_MS", limits.WATCHDOG_MIN_MS, "u16", "SET_WATCHDOG's lower bound"),
    Limit("WATCHDOG_MAX_MS", limits.WATCHDOG_MAX_MS, "u16", "SET_WATCHDOG's upper bound"),
    Limit("SYNC_MIN_TICKS", limits.SYNC_MIN_TICKS, "u8", "shortest sync interval, ticks"),
    Limit("SYNC_SPAN_MASK", limits.SYNC_SPAN_MASK, "u8", "sync interval: min + (x & mask)"),
    Limit("SYNC_BOOT_STATE", limits.SYNC_BOOT_STATE, "u16", "sync generator after boot", 4),
    Limit("COUNTS_PER_REV_MIN", limits.COUNTS_PER_REV_MIN, "u16", "settings: fewest counts/rev"),
    Limit("SETTINGS_VERSION", limits.SETTINGS_VERSION, "u8", "the settings record's layout"),
)


PACKED: tuple[str, ...] = ("SET_SETTINGS",)
"""Messages that also get a packed struct of their wire layout (``Packed<Name>``) in C++: the
firmware keeps the settings record as those bytes (in RAM, EEPROM and on the wire alike), which
saves it an encoder and a decoder."""


def messages() -> tuple[MessageSpec, ...]:
    """Every message type, in increasing type order (:data:`.messages.MESSAGES`)."""
    return MESSAGES
