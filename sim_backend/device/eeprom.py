"""The board's EEPROM: what the settings record lives in, optionally kept in a file.

1 KB (the Uno's), erased to 0xFF; a byte whose value changes takes the AVR's 3.4 ms to write
(4 control ticks: the device cannot write the next one before), as the sketch's background writer
expects. With a file (``sim://?eeprom=PATH``, ``eccbridge sim --eeprom FILE``) the contents
persist between runs: the file is the raw 1024 bytes, the format ``avrdude -U
eeprom:r:FILE:r`` reads from a real board and writes back, so a rig's settings can move between
the board and the simulator. One object outlives the devices built on it (a DTR reset makes a new
device, the EEPROM stays), like the chip.
"""

from __future__ import annotations

import os
from pathlib import Path

from eccbridge.errors import UsageError

SIZE = 1024
WRITE_TICKS = 4
"""Control ticks a byte's write keeps the EEPROM busy (3.4 ms on the ATmega328P)."""


class Eeprom:
    """The bytes, the write in progress, and the file they are kept in (if any)."""

    def __init__(self, path: str | Path | None = None) -> None:
        self.path = Path(path) if path is not None else None
        self.data = bytearray(b"\xff" * SIZE)
        self.writes = 0
        """Bytes written since power-on (each one a changed byte)."""
        self._busy_ticks = 0
        self._dirty = False
        if self.path is not None and self.path.exists():
            stored = self.path.read_bytes()
            if len(stored) > SIZE:
                raise UsageError(f"EEPROM file {self.path}: {len(stored)} bytes, more than {SIZE}")
            self.data[: len(stored)] = stored

    def power_on(self) -> None:
        """A new device boots on this EEPROM (a reset ends a write in progress)."""
        self._busy_ticks = 0

    def read(self, addr: int, n: int) -> bytes:
        """``eeprom_read_block``."""
        return bytes(self.data[addr : addr + n])

    def ready(self) -> bool:
        """``eeprom_is_ready``: no write in progress."""
        return self._busy_ticks == 0

    def update_byte(self, addr: int, value: int) -> None:
        """``eeprom_update_byte``: write ``value`` at ``addr`` if it differs (then busy)."""
        if self.data[addr] != value:
            self.data[addr] = value
            self.writes += 1
            self._busy_ticks = WRITE_TICKS
            self._dirty = True

    def tick(self) -> None:
        """One control tick passed: a write in progress gets on; a finished one is saved."""
        if self._busy_ticks:
            self._busy_ticks -= 1
        elif self._dirty:
            self.save()

    def mark_changed(self) -> None:
        """The bytes were changed from outside (the EEPROM of the firmware in simavr)."""
        self._dirty = True

    def save(self) -> None:
        """Write the contents to the file now (atomically), if there is one and they changed."""
        if self.path is None or not self._dirty:
            return
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_bytes(bytes(self.data))
        os.replace(tmp, self.path)
        self._dirty = False
