"""Finding the board: which serial port is the rig's, and what to do when the port is not allowed.

A rig owner's first questions are "which port is it?" and "why is permission denied?". The USB ids
answer the first: an Uno or Mega enumerates with Arduino's own vendor id, and the common clones
with a CH340, FTDI or CP210x bridge. ``--port auto`` picks the one likely board when there is
exactly one, and otherwise names the candidates (the user decides, never the host by guessing).
"""

from __future__ import annotations

import errno
import os
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from eccbridge.errors import UsageError
from eccbridge.rig.errors import RigConnectionError

AUTO = "auto"
PORT_ENV = "ECCBRIDGE_PORT"
"""Environment variable naming the rig's port (a path, a URL or ``auto``)."""

ARDUINO_VIDS = {0x2341: "Arduino", 0x2A03: "Arduino (arduino.org)"}
"""Vendor ids of Arduino's own boards (their USB interface chip carries Arduino's id)."""
BRIDGE_CHIPS = {
    (0x1A86, 0x7523): "CH340 (Uno/Nano clone)",
    (0x1A86, 0x5523): "CH341 (clone)",
    (0x0403, 0x6001): "FTDI FT232R (clone, older boards)",
    (0x0403, 0x6015): "FTDI FT231X (clone)",
    (0x10C4, 0xEA60): "CP210x (clone)",
}
"""USB-serial bridges that clones of the Uno and Mega use."""
UDEV_RULE = "docs/udev/99-eccbridge.rules"


@dataclass(frozen=True)
class PortEntry:
    """One serial port as ``eccbridge ports`` shows it."""

    device: str
    vid: int | None
    pid: int | None
    serial_number: str | None
    description: str
    board: str | None
    """Why it looks like a board (``Arduino``, ``CH340 (Uno/Nano clone)``...), or None."""

    @property
    def vid_pid(self) -> str:
        """``VVVV:PPPP`` in hex, or ``-`` for a port without USB ids."""
        if self.vid is None or self.pid is None:
            return "-"
        return f"{self.vid:04X}:{self.pid:04X}"

    def as_dict(self) -> dict[str, Any]:
        """The entry for ``--json``."""
        return {
            "device": self.device,
            "vid_pid": None if self.vid_pid == "-" else self.vid_pid,
            "serial_number": self.serial_number,
            "description": self.description,
            "likely_board": self.board is not None,
            "board": self.board,
        }


def classify(vid: int | None, pid: int | None) -> str | None:
    """What kind of board a USB id suggests, or None if it is not a likely board."""
    if vid is None:
        return None
    if vid in ARDUINO_VIDS:
        return ARDUINO_VIDS[vid]
    return BRIDGE_CHIPS.get((vid, pid if pid is not None else -1))


def list_ports(infos: Iterable[Any] | None = None) -> list[PortEntry]:
    """The serial ports (pyserial's ``comports()`` unless ``infos`` is given), by device name."""
    if infos is None:
        from serial.tools import list_ports as pyserial_ports

        infos = pyserial_ports.comports()
    entries = [
        PortEntry(
            device=info.device,
            vid=info.vid,
            pid=info.pid,
            serial_number=info.serial_number,
            description=info.description if info.description not in (None, "n/a") else "-",
            board=classify(info.vid, info.pid),
        )
        for info in infos
    ]
    return sorted(entries, key=lambda e: e.device)


def choose_board(entries: Sequence[PortEntry]) -> str:
    """The device of the one likely board; a clear error when there are none or several."""
    boards = [e for e in entries if e.board is not None]
    if len(boards) == 1:
        return boards[0].device
    if not boards:
        others = ", ".join(e.device for e in entries) or "none"
        raise RigConnectionError(
            "--port auto: no board found (no port with an Arduino, CH340, FTDI or CP210x USB id; "
            f"serial ports: {others}); plug the board in, or give --port PATH"
        )
    names = ", ".join(f"{e.device} ({e.board})" for e in boards)
    raise UsageError(f"--port auto: {len(boards)} boards found: {names}; choose one with --port")


def resolve_port(port: str | None, infos: Iterable[Any] | None = None) -> str:
    """The port to open: ``port`` as given, else ``$ECCBRIDGE_PORT``, else ``auto``'s choice."""
    if not port:
        port = os.environ.get(PORT_ENV, "").strip() or AUTO
    if port.lower() != AUTO:
        return port
    return choose_board(list_ports(infos))


def permission_hint(device: str, exc: BaseException) -> str | None:
    """What to do about a port the user may not open, or None if ``exc`` is not that."""
    err = getattr(exc, "errno", None)
    if err not in (errno.EACCES, errno.EPERM) and "Permission denied" not in str(exc):
        return None
    group = _device_group(device)
    if sys.platform == "darwin":
        return f"permission denied on {device}: check the port's owner with `ls -l {device}`"
    who = os.environ.get("USER", "$USER")
    return (
        f"permission denied on {device}: add yourself to its group ("
        f"`sudo usermod -aG {group} {who}`, then log out and in again), or install the udev rule "
        f"{UDEV_RULE} (see docs/bringup.md)"
    )


def _device_group(device: str) -> str:
    """The group owning ``device`` (dialout on Debian/Ubuntu, uucp on Arch), if it can be read."""
    try:
        import grp  # POSIX only

        return grp.getgrgid(os.stat(device).st_gid).gr_name
    except (ImportError, OSError, KeyError):
        return "uucp" if os.path.exists("/etc/arch-release") else "dialout"
