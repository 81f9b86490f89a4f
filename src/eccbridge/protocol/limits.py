"""Numeric limits of the protocol that are not payload layouts (``docs/protocol.md`` §3-4).

A device refuses a value outside these with ``E_OUT_OF_RANGE``; the host may check them first to
give a clearer error. They are part of the one table (:mod:`eccbridge.protocol.table`) that the
firmware's header and the Python port's constants are generated from.
"""

from __future__ import annotations

WATCHDOG_MIN_MS = 50
"""Shortest host-watchdog timeout ``SET_WATCHDOG`` accepts."""
WATCHDOG_MAX_MS = 10_000
"""Longest host-watchdog timeout ``SET_WATCHDOG`` accepts."""

SYNC_MIN_TICKS = 50
"""Shortest interval between two sync-output edges, control ticks (spec §3.1)."""
SYNC_SPAN_MASK = 127
"""The interval is ``SYNC_MIN_TICKS + (x & SYNC_SPAN_MASK)`` for the generator's next state x."""
SYNC_BOOT_STATE = 0xACE1
"""The sync generator's state after boot."""

COUNTS_PER_REV_MIN = 4
"""Fewest encoder counts per revolution the settings accept (one quadrature cycle)."""
SETTINGS_VERSION = 1
"""Version of the settings record's layout in non-volatile memory (docs/firmware.md).

Fields are only ever appended: a record of an earlier version is a prefix of this one's, read
field by field on boot, the fields it lacks taking their defaults (``SettingsStatus.MIGRATED``).
"""
