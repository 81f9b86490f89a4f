"""``report.h`` / ``report.cpp``: every outgoing frame, and the queue events wait in.

Answers always go out; telemetry is dropped when the transmit ring lacks room for it and one
answer (its ``tel_seq`` still counts); events wait in a small queue until there is room.
"""

from __future__ import annotations

from collections import deque
from typing import Protocol

from eccbridge import protocol as p

from .config_defaults import EVENT_QUEUE, TX_RESERVE
from .protocol import wire_size
from .protocol_defs import PL_EVENT, PL_TELEMETRY

TELEMETRY_WIRE_BYTES = wire_size(PL_TELEMETRY)
EVENT_WIRE_BYTES = wire_size(PL_EVENT)


class EventQueue:
    """``EventQueue`` (report.h): events wait here until the transmit ring has room."""

    CAP = EVENT_QUEUE
    __slots__ = ("dropped", "ev")

    def __init__(self) -> None:
        self.ev: deque[tuple[int, int, int, int]] = deque()
        self.dropped = 0

    def push(self, t_us: int, event: int, wheel: int, detail: int) -> None:
        """Queue ``EVENT(t_us, event, wheel, detail)``; a full queue loses it (counted)."""
        if len(self.ev) >= self.CAP:
            self.dropped = min(0xFF, self.dropped + 1)
            return
        self.ev.append((t_us & 0xFFFF_FFFF, event, wheel, detail & 0xFFFF))


class TxPort(Protocol):
    """``serial_tx_space`` / ``serial_write``: the UART transmit ring."""

    def space(self) -> int:
        """Free bytes now."""
        ...

    def write(self, frame: bytes) -> None:
        """Queue a whole frame (on the board it waits for room)."""
        ...


class Reporter:
    """``Reporter``: every outgoing frame, numbered with the device's transmit counter."""

    __slots__ = ("events", "port", "tel_dropped", "tx_seq")

    def __init__(self, port: TxPort) -> None:
        self.port = port
        self.tx_seq = 0
        self.tel_dropped = 0
        self.events = EventQueue()

    def send(self, msg: p.Message) -> None:
        """Write one frame with the next transmit seq."""
        self.port.write(p.encode(msg, self.tx_seq))
        self.tx_seq = (self.tx_seq + 1) & 0xFFFF

    def telemetry(self, m: p.Telemetry) -> bool:
        """Send ``m`` if the port has room for it and one answer besides."""
        if self.port.space() < TELEMETRY_WIRE_BYTES + TX_RESERVE:
            self.tel_dropped = min(0xFFFF, self.tel_dropped + 1)
            return False
        self.send(m)
        return True

    def flush_events(self) -> None:
        """Send queued events while there is room."""
        ev = self.events.ev
        while ev and self.port.space() >= EVENT_WIRE_BYTES:
            self.send(p.Event(*ev.popleft()))
