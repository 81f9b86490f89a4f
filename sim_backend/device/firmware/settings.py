"""``settings.h`` / ``settings.cpp``: the settings record kept in EEPROM (spec §3.2).

As in the sketch the record is kept as its wire bytes (``SET_SETTINGS``'s payload), the same in
RAM, on the wire and in EEPROM; :func:`fields` decodes it for reading. EEPROM image from address
0: the settings version, the record of that version, its CRC-16 (little-endian) over both.
"""

from __future__ import annotations

import math

from eccbridge import protocol as p

from .config_defaults import (
    CONTROL_RATE_HZ,
    ENC0_REVERSE,
    ENC1_REVERSE,
    ENCODER_CPR,
    MOTOR0_REVERSE,
    MOTOR1_REVERSE,
    PID_KD,
    PID_KFF,
    PID_KI,
    PID_KP,
    TELEMETRY_HZ,
    WATCHDOG_MS,
)
from .protocol_defs import (
    COUNTS_PER_REV_MIN,
    PL_SET_SETTINGS,
    SETTINGS_BLANK,
    SETTINGS_CORRUPT,
    SETTINGS_MIGRATED,
    SETTINGS_STORED,
    SETTINGS_VERSION,
    WATCHDOG_MAX_MS,
    WATCHDOG_MIN_MS,
)

_SPEC = p.spec_of("SET_SETTINGS")
SETTINGS_IMAGE_SIZE = 1 + PL_SET_SETTINGS + 2
SETTINGS_ERASED = 0xFF
"""The version byte of an erased EEPROM."""
SETTINGS_SIZES = (PL_SET_SETTINGS,)
"""The record's size in the layout of each settings version, 1 .. SETTINGS_VERSION."""
assert len(SETTINGS_SIZES) == SETTINGS_VERSION


def fields(record: bytes) -> p.SetSettings:
    """The record's fields."""
    msg: p.SetSettings = _SPEC.unpack(record, 0)
    return msg


def record_of(msg: p.SetSettings) -> bytes:
    """The wire bytes of a record."""
    return _SPEC.pack(msg)


def settings_defaults() -> bytes:
    """``settings_defaults``: the firmware's defaults, no name."""
    g = (PID_KP, PID_KI, PID_KD, PID_KFF)
    return record_of(
        p.SetSettings(
            ENCODER_CPR, ENC0_REVERSE, ENC1_REVERSE, MOTOR0_REVERSE, MOTOR1_REVERSE,
            WATCHDOG_MS, TELEMETRY_HZ, *g, *g, b"",
        )
    )  # fmt: skip


def _image_crc(record: bytes, version: int) -> int:
    return p.crc16_ccitt(bytes((version,)) + record)


def settings_load(image: bytes, sizes: tuple[int, ...] = SETTINGS_SIZES) -> tuple[int, bytes]:
    """``settings_load``: ``(status, record in force)`` from the EEPROM's first bytes."""
    defaults = settings_defaults()
    version = image[0]
    if version == SETTINGS_ERASED:
        return SETTINGS_BLANK, defaults
    if version == 0 or version > len(sizes):
        return SETTINGS_CORRUPT, defaults
    size = sizes[version - 1]
    stored = bytes(image[1 : 1 + size])
    if _image_crc(stored, version) != image[1 + size] | image[2 + size] << 8:
        return SETTINGS_CORRUPT, defaults
    record = stored + defaults[size:]  # the fields an older version lacks keep their defaults
    if settings_check(record) >= 0:
        return SETTINGS_CORRUPT, defaults
    return (SETTINGS_STORED if version == len(sizes) else SETTINGS_MIGRATED), record


def _gain_ok(g: float) -> bool:
    return math.isfinite(g) and not g < 0.0


def settings_check(record: bytes) -> int:
    """``settings_check``: the index of the first field out of its range, or -1."""
    r = fields(record)
    if r.counts_per_rev < COUNTS_PER_REV_MIN:
        return 0
    for i, flag in enumerate((r.enc0_reverse, r.enc1_reverse, r.motor0_reverse, r.motor1_reverse)):
        if flag > 1:
            return 1 + i
    if not WATCHDOG_MIN_MS <= r.watchdog_ms <= WATCHDOG_MAX_MS:
        return 5
    if r.telemetry_hz > CONTROL_RATE_HZ:
        return 6
    for k, g in enumerate(r[7:15]):
        if not _gain_ok(g):
            return 7 + k
    ended = False
    for c in r.name:
        if c == 0:
            ended = True
        elif ended or not 0x20 <= c <= 0x7E:
            return 15
    return -1


class SettingsWriter:
    """``SettingsWriter``: hands the EEPROM image of a record out byte by byte."""

    __slots__ = ("crc", "pos")
    IDLE = 0xFF

    def __init__(self) -> None:
        self.pos = self.IDLE
        self.crc = 0

    def start(self, record: bytes) -> None:
        """A new record to store, from its first byte."""
        self.crc = _image_crc(record, SETTINGS_VERSION)
        self.pos = 0

    def busy(self) -> bool:
        """Whether bytes (or the last one's write) are pending."""
        return self.pos != self.IDLE

    def next(self, record: bytes) -> tuple[int, int] | None:
        """``SettingsWriter::next`` (the EEPROM is ready): ``(address, value)``, or None when the
        last byte's write is over (then idle)."""
        pos = self.pos
        if pos >= SETTINGS_IMAGE_SIZE:
            self.pos = self.IDLE
            return None
        if pos == 0:
            value = SETTINGS_VERSION
        elif pos <= PL_SET_SETTINGS:
            value = record[pos - 1]
        else:
            value = self.crc & 0xFF if pos == PL_SET_SETTINGS + 1 else self.crc >> 8
        self.pos = pos + 1
        return pos, value
