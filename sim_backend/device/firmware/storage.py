"""``storage.h`` / ``storage.cpp``: the settings' EEPROM, as the sketch's main loop uses it.

The EEPROM itself is the board's (:class:`sim_backend.device.eeprom.Eeprom`): read at boot,
written a byte at a time in the background when it is ready.
"""

from __future__ import annotations

from typing import Protocol

from .device import Device
from .settings import SETTINGS_IMAGE_SIZE


class EepromChip(Protocol):
    """What the sketch uses of the EEPROM."""

    def read(self, addr: int, n: int) -> bytes:
        """``eeprom_read_block``."""
        ...

    def ready(self) -> bool:
        """``eeprom_is_ready``."""
        ...

    def update_byte(self, addr: int, value: int) -> None:
        """``eeprom_update_byte``: starts a write only if the byte differs."""
        ...


def storage_read(eeprom: EepromChip) -> bytes:
    """``storage_read``: the settings image at address 0, for the device's boot."""
    return eeprom.read(0, SETTINGS_IMAGE_SIZE)


def storage_service(d: Device, eeprom: EepromChip, now_us: int) -> tuple[int, int] | None:
    """``storage_service``: one step of a pending settings write; the byte written, if any."""
    if not d.settings_out.busy() or not eeprom.ready():
        return None
    byte = d.settings_write(now_us)
    if byte is not None:
        eeprom.update_byte(*byte)
    return byte
