"""What the rig client hands out: device identity, telemetry samples, counters.

Kept apart from the client so that listeners (CSV writer, controllers) can depend on these plain
records without importing the threaded client.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from eccbridge import protocol as p

Q15 = 32767.0
SETTINGS_STATUS: dict[int, str] = {
    p.SettingsStatus.STORED: "stored",
    p.SettingsStatus.MIGRATED: "migrated from an earlier firmware's record",
    p.SettingsStatus.BLANK: "none stored: the defaults (blank EEPROM)",
    p.SettingsStatus.CORRUPT: "unreadable: the defaults (corrupt EEPROM)",
}


def settings_status_text(status: int) -> str:
    """``HELLO_REPLY.settings`` in words."""
    return SETTINGS_STATUS.get(status, f"status {status}")


@dataclass(frozen=True, slots=True)
class DeviceInfo:
    """The handshake result (``HELLO_REPLY``) in host units, plus where the rig was opened."""

    port: str
    reply: p.HelloReply

    @property
    def board_name(self) -> str:
        """A readable board name (``board`` numbers this version does not know stay numbers)."""
        try:
            return p.Board(self.reply.board).name.lower()
        except ValueError:
            return f"board {self.reply.board}"

    @property
    def firmware(self) -> str:
        """``major.minor.patch`` of the device's firmware."""
        r = self.reply
        return f"{r.fw_major}.{r.fw_minor}.{r.fw_patch}"

    @property
    def capabilities(self) -> p.Capability:
        """The capability bits this version names."""
        return p.Capability(self.reply.capabilities & sum(int(c) for c in p.Capability))

    def has(self, cap: p.Capability) -> bool:
        """Whether the device offers ``cap``."""
        return bool(self.reply.capabilities & cap)

    @property
    def counts_per_rev(self) -> int:
        """Encoder counts per wheel revolution."""
        return self.reply.counts_per_rev

    def lines(self) -> list[str]:
        """``key: value`` lines for ``eccbridge info``."""
        r = self.reply
        caps = ", ".join(str(c.name).lower() for c in p.Capability if r.capabilities & c) or "none"
        return [
            f"port: {self.port}",
            f"board: {self.board_name}",
            f"firmware: {self.firmware}",
            f"protocol: {r.protocol_version} (schema 0x{r.schema_hash:08X})",
            f"wheels: {r.n_wheels}",
            f"counts_per_rev: {r.counts_per_rev}",
            f"control_rate_hz: {r.control_rate_hz}",
            f"max_telemetry_hz: {r.max_telemetry_hz}",
            f"max_profile_points: {r.max_profile_points}",
            f"watchdog_ms: {r.watchdog_ms}",
            f"baud: {r.baud}",
            f"capabilities: {caps}",
            f"settings: {settings_status_text(r.settings)}",
        ]


@dataclass(frozen=True, slots=True)
class Sample:
    """One telemetry frame with its unwrapped device time and, from a simulated rig, the truth.

    ``t_s`` is device time in seconds since the first telemetry frame of the session, unwrapped
    across the 32-bit microsecond counter's wrap (71.6 min), so that long runs stay monotonic.
    """

    t_s: float
    seq: int
    telemetry: p.Telemetry
    truth: p.GroundTruth | None = None

    @property
    def duty0(self) -> float:
        """Wheel 0's applied duty in [-1, 1]."""
        return self.telemetry.duty0_q15 / Q15

    @property
    def duty1(self) -> float:
        """Wheel 1's applied duty in [-1, 1]."""
        return self.telemetry.duty1_q15 / Q15


@dataclass
class RigStats:
    """Counters of one rig session (across reconnections).

    ``frames_ok`` and ``dropped`` come from the stream decoder (dropped by cause: ``crc``,
    ``cobs``, ``length``, ``unknown_type``); ``telemetry_lost`` counts gaps in ``tel_seq``, so it
    is exact even when the lost frames never reached the decoder at all.
    """

    frames_ok: int = 0
    dropped: dict[str, int] = field(default_factory=dict)
    telemetry: int = 0
    telemetry_lost: int = 0
    queue_overflows: int = 0
    retransmits: int = 0
    commands: int = 0
    heartbeats: int = 0
    heartbeats_unanswered: int = 0
    reader_gap_max_s: float = 0.0
    """Longest wall time between two reads of the reader thread (a stalled host shows here)."""
    events: int = 0
    host_timeouts: int = 0
    reconnects: int = 0
    listener_errors: int = 0

    @property
    def crc_errors(self) -> int:
        """Frames dropped for a bad CRC."""
        return self.dropped.get("crc", 0)

    @property
    def dropped_total(self) -> int:
        """Frames dropped by the decoder, whatever the cause."""
        return sum(self.dropped.values())

    def summary(self) -> str:
        """One line for the end of a run."""
        causes = ", ".join(f"{k} {v}" for k, v in sorted(self.dropped.items()) if v) or "none"
        return (
            f"frames {self.frames_ok}, telemetry {self.telemetry}, "
            f"telemetry lost {self.telemetry_lost}, bad frames dropped {self.dropped_total} "
            f"({causes}), retransmits {self.retransmits}, reconnects {self.reconnects}"
        )


class TimeUnwrapper:
    """Turns the device's wrapping 32-bit microsecond clock into monotonic seconds.

    Time 0 is the first value seen; after :meth:`reset` (the device rebooted, its clock restarts)
    time continues from the last value returned, so a reconnected run stays monotonic.
    """

    def __init__(self) -> None:
        self._first: int | None = None
        self._last = 0
        self._wraps = 0
        self._offset_s = 0.0
        self._last_s = 0.0

    def reset(self) -> None:
        """The device's clock restarts; keep counting from the last time returned."""
        self._offset_s = self._last_s
        self._first = None

    def __call__(self, t_us: int) -> float:
        if self._first is None:
            self._first = t_us
            self._wraps = 0
        elif t_us < self._last and self._last - t_us > 1 << 31:
            self._wraps += 1
        self._last = t_us
        self._last_s = self._offset_s + (t_us + (self._wraps << 32) - self._first) / 1e6
        return self._last_s


def finite_or_nan(x: float) -> float:
    """``x`` if finite, else NaN (the CSV writes no infinities)."""
    return x if math.isfinite(x) else math.nan
