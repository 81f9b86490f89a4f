"""``device.h`` / ``device.cpp``: the whole device apart from its hardware.

Motion, safety, telemetry and answers; :mod:`.commands` handles the received frames. The virtual
device (``sim_backend/device/core.py``, the sketch's ``loop()`` and its board) owns one
:class:`Device`, as the sketch does.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

from eccbridge import protocol as p

from . import commands
from .config import N_WHEELS, max_telemetry_hz
from .config_defaults import BAUD, CONTROL_RATE_HZ
from .control import TickScheduler, f32, wrap_i32
from .motion import Motion
from .protocol_defs import (
    BOARD_UNO,
    EV_BOOT,
    EV_ESTOP,
    EV_HOST_TIMEOUT,
    EV_SETTINGS_SAVED,
    TF_CONTROL_OVERRUN,
    TF_ESTOP,
    TF_HOST_TIMEOUT,
    TF_MCU_WATCHDOG_RESET,
    TF_PROFILE_RUNNING,
    TF_RX_ERROR,
    TF_SATURATED0,
    TF_SATURATED1,
    TF_SYNC_LED,
)
from .report import Reporter, TxPort
from .safety import EstopLatch, HostWatchdog
from .settings import SETTINGS_SIZES, SettingsWriter, fields, settings_load
from .sync import SyncOutput

CAPABILITIES_FW = commands.CAPABILITIES_FW


class LinkStats(NamedTuple):
    """Receive-side counters of the UART driver and the decoder (cumulative, wrapping u16)."""

    rx_errors: int
    rx_overflows: int


def duty_q15(duty: float) -> int:
    """``duty_q15``: ``duty * 32767`` rounded half away from zero, in float."""
    v = f32(duty * 32767.0)
    return int(f32(v + 0.5)) if v >= 0.0 else int(f32(v - 0.5))


class Device:
    """``Device``: motion, safety, telemetry and answers; :meth:`handle` is ``commands_handle``.

    Simulator-only additions, inert on the firmware's path: :attr:`ground_truth` records
    SET_TELEMETRY's flag (the firmware validates it and ignores it) and selects the lower rate cap
    :attr:`max_telemetry_hz_gt`; :attr:`on_telemetry` runs after each telemetry frame sent (the
    virtual device sends GROUND_TRUTH there); the identity in HELLO_REPLY (board, capabilities,
    baud) is settable.
    """

    def __init__(
        self,
        port: TxPort,
        raw: tuple[int, int],
        reset_cause: int,
        eeprom: bytes,
        *,
        baud: int = BAUD,
        board: int = BOARD_UNO,
        capabilities: int = CAPABILITIES_FW,
    ) -> None:
        """``device_init``: ``eeprom`` the settings image at EEPROM address 0."""
        self.enc_offset = list(raw)
        self.count = [0] * N_WHEELS
        self.motion = Motion(raw)
        self.host_wd = HostWatchdog()
        self.settings_status, self.settings = settings_load(eeprom, SETTINGS_SIZES)
        """Where the settings came from (HELLO_REPLY.settings), and the record in force (bytes)."""
        self.settings_out = SettingsWriter()
        self.apply_settings()
        self.estop = EstopLatch()
        self.sched = TickScheduler()
        self.out = Reporter(port)
        self.sync = SyncOutput()
        # AnswerMemory: (seq, type, nack, error, value) of the last answered command
        self.last: tuple[int, int, bool, int, int] | None = None
        self.tel_seq = 0
        self.rx_seen = 0
        self.reset_cause = reset_cause
        self.mcu_wdt_reset = bool(reset_cause & 0x08)
        self.baud = baud
        self.board = board
        self.capabilities = capabilities
        self.max_telemetry_hz = max_telemetry_hz(baud)
        self.max_telemetry_hz_gt = self.max_telemetry_hz
        self.ground_truth = False
        self.on_telemetry: Callable[[int], None] | None = None
        boot_hz = fields(self.settings).telemetry_hz
        self.tel_n, _ = commands.telemetry_divider(boot_hz, CONTROL_RATE_HZ, self.max_telemetry_hz)
        self.tel_countdown = 1

    @property
    def enc_reverse(self) -> tuple[bool, bool]:
        """The settings' encoder polarities, as the sketch hands them to ``encoders_read``."""
        return bool(self.settings[2]), bool(self.settings[3])

    @property
    def motor_reverse(self) -> tuple[bool, bool]:
        """The settings' motor polarities, as the sketch hands them to ``motors_apply``."""
        return bool(self.settings[4]), bool(self.settings[5])

    def apply_settings(self) -> None:
        """``device_apply_settings``: counts per revolution, gains, host watchdog in force."""
        r = fields(self.settings)
        mo = self.motion
        mo.set_counts_per_rev(r.counts_per_rev)
        mo.set_gains(0, r.kp0, r.ki0, r.kd0, r.kff0)
        mo.set_gains(1, r.kp1, r.ki1, r.kd1, r.kff1)
        self.host_wd.set_timeout(r.watchdog_ms)

    def settings_write(self, now_us: int) -> tuple[int, int] | None:
        """``device_settings_write`` (the EEPROM is ready, a write pending): the next byte, or
        None when the record is stored (EVENT(SETTINGS_SAVED) queued)."""
        byte = self.settings_out.next(self.settings)
        if byte is None:
            self.out.events.push(now_us, EV_SETTINGS_SAVED, 0, 0)
        return byte

    def handle(self, f: p.Frame, now_us: int, raw: tuple[int, int]) -> None:
        """``commands_handle`` (:func:`.commands.handle`): one valid received frame."""
        commands.handle(self, f, now_us, raw)

    def hello_reply(self, hello_seq: int) -> p.HelloReply:
        """``commands_hello_reply`` with the seq of the HELLO answered."""
        return commands.hello_reply(self, hello_seq)

    def boot_event(self, now_us: int) -> None:
        """``device_boot_event``: queue EVENT(BOOT) with the reset cause."""
        self.out.events.push(now_us, EV_BOOT, 0, self.reset_cause)

    def service_estop(self, now_us: int) -> None:
        """``device_service_estop``: EVENT(ESTOP) first, then every wheel idle; once per latch."""
        if self.estop.take_new():
            self.out.events.push(now_us, EV_ESTOP, 0, 0)
            self.motion.idle_all(self.out.events, now_us)

    def tick(self, t_us: int, raw: tuple[int, int], link: LinkStats) -> None:
        """``device_tick``: one control tick at ``t_us`` with the raw counts read at its start.

        The sketch has written :attr:`sync` ``.out`` to the sync output's pin just before.
        """
        self.sync.tick(t_us, self.out.events)  # first: the edge the pin write just made
        self.service_estop(t_us)
        if self.host_wd.check(t_us):
            self.out.events.push(t_us, EV_HOST_TIMEOUT, 0, 0)
            self.motion.idle_all(self.out.events, t_us)
        count = self.count
        for i in range(N_WHEELS):
            count[i] = wrap_i32(raw[i] - self.enc_offset[i])
        self.motion.tick(raw, count, self.out.events, t_us)
        if self.tel_n != 0:
            self.tel_countdown = (self.tel_countdown - 1) & 0xFFFF
            if self.tel_countdown == 0:
                self.tel_countdown = self.tel_n
                self._send_telemetry(t_us, link)

    def _send_telemetry(self, t_us: int, link: LinkStats) -> None:
        mo = self.motion
        w0, w1 = mo.w
        scale = mo.scale.speed_scale
        rx_total = (link.rx_errors + link.rx_overflows) & 0xFFFF
        flags = 0
        if self.host_wd.tripped:
            flags |= TF_HOST_TIMEOUT
        if self.estop.latched:
            flags |= TF_ESTOP
        if mo.profile_running():
            flags |= TF_PROFILE_RUNNING
        if self.sched.overran:
            flags |= TF_CONTROL_OVERRUN
        if rx_total != self.rx_seen:
            flags |= TF_RX_ERROR
        if self.mcu_wdt_reset:
            flags |= TF_MCU_WATCHDOG_RESET
        if w0.saturated():
            flags |= TF_SATURATED0
        if w1.saturated():
            flags |= TF_SATURATED1
        if self.sync.pin:
            flags |= TF_SYNC_LED
        m = p.Telemetry(
            t_us & 0xFFFF_FFFF, self.tel_seq, self.count[0], self.count[1], w0.est.w(scale),
            w1.est.w(scale), w0.speed_setpoint(), w1.speed_setpoint(), duty_q15(w0.duty_out),
            duty_q15(w1.duty_out), flags, w0.mode, w1.mode, self.sched.loop_max,
            self.sched.overruns, link.rx_errors & 0xFFFF, link.rx_overflows & 0xFFFF,
        )  # fmt: skip
        self.tel_seq = (self.tel_seq + 1) & 0xFFFF_FFFF
        if self.out.telemetry(m) and self.on_telemetry is not None:
            self.on_telemetry(t_us)
        self.sched.clear_max()
        self.rx_seen = rx_total
