"""Opening a port: a device path, a pyserial URL, or a URL whose handler another package provides.

Stand-in devices plug in as pyserial URL handlers (``serial/urlhandler/protocol_<scheme>.py`` in
a package listed in ``serial.protocol_handler_packages``). A package announces the schemes it
handles with an entry point in the group :data:`PORT_HANDLER_GROUP`, e.g. in ``pyproject.toml``::

    [project.entry-points."eccbridge.port_handlers"]
    sim = "sim_backend.transports"

Loading the entry point imports that module, which registers its package with pyserial; the host
never names a handler's package in its code (python-can finds its interfaces the same way).

A port may also carry its own clock (:class:`DeviceClock`), such as a simulated device whose time
is not the wall clock; the rig client then measures its timeouts on that clock.
"""

from __future__ import annotations

import os
from importlib.metadata import entry_points
from typing import Protocol, runtime_checkable

import serial

from eccbridge.errors import EccbridgeError, UsageError
from eccbridge.rig.errors import RigConnectionError

PORT_HANDLER_GROUP = "eccbridge.port_handlers"
DEFAULT_BAUD = 115200
READ_TIMEOUT_S = 0.02
"""Longest a blocked read waits before the reader looks at its heartbeat schedule."""


class SerialPort(Protocol):
    """What the client needs from a pyserial port (a real one or a URL handler's)."""

    timeout: float | None

    def read(self, size: int = 1) -> bytes: ...

    def write(self, data: bytes, /) -> int | None: ...

    @property
    def in_waiting(self) -> int: ...

    def close(self) -> None: ...


@runtime_checkable
class DeviceClock(Protocol):
    """A device's own clock, offered by a port whose device time is not the wall clock.

    ``lockstep`` is true when device time passes only while the host reads (so a waiting host must
    keep reading rather than sleep); ``now_s()`` is the device's time in seconds.
    """

    @property
    def lockstep(self) -> bool: ...

    def now_s(self) -> float: ...


@runtime_checkable
class ClockedPort(Protocol):
    """A port that knows its device's clock (``None`` while it has none to offer)."""

    @property
    def device_clock(self) -> DeviceClock | None: ...


def device_clock(port: object) -> DeviceClock | None:
    """``port``'s own clock, or None when the wall clock applies."""
    if isinstance(port, ClockedPort):
        return port.device_clock
    return None


def is_url(port: str) -> bool:
    """Whether ``port`` is a pyserial URL (``sim://``, ``socket://``, ``loop://``...)."""
    return "://" in port


def load_port_handler(url: str) -> None:
    """Load the package that handles ``url``'s scheme, if an installed package announces one."""
    scheme = url.split("://", 1)[0].lower()
    for ep in entry_points(group=PORT_HANDLER_GROUP):
        if ep.name.lower() == scheme:
            ep.load()
            return


def open_port(port: str, baud: int = DEFAULT_BAUD) -> SerialPort:
    """Open a device path or a pyserial URL; failures become :class:`RigConnectionError`.

    A URL whose scheme an installed package handles (an entry point of
    :data:`PORT_HANDLER_GROUP`) loads that handler first. A bad URL is a :class:`UsageError`.
    """
    try:
        if is_url(port):
            load_port_handler(port)
            handle: SerialPort = serial.serial_for_url(port, baudrate=baud, timeout=READ_TIMEOUT_S)
        else:
            # Exclusive (flock, POSIX): a second program cannot take over a rig in use.
            handle = serial.Serial(port, baud, timeout=READ_TIMEOUT_S, exclusive=os.name == "posix")
    except EccbridgeError:
        raise
    except ValueError as exc:
        raise UsageError(f"bad port {port!r}: {exc}") from None
    except (serial.SerialException, OSError) as exc:
        if "exclusively lock" in str(exc):
            raise RigConnectionError(
                f"cannot open {port}: another program has it open (a rig has one controller)"
            ) from None
        from eccbridge.rig.discovery import permission_hint

        hint = permission_hint(port, exc)
        raise RigConnectionError(hint or f"cannot open {port}: {exc}") from None
    return handle
