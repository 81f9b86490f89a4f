"""``commands.h`` / ``commands.cpp``: received frames, dedup, validation, dispatch, answers.

Order of checks for every motion command: wheel mask (``E_BAD_WHEEL``), emergency stop
(``E_ESTOP_ACTIVE``), then the values in payload order (``E_OUT_OF_RANGE``, detail = field
index), then profile state. A refused command changes nothing.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from eccbridge import protocol as p

from .config import FW_VERSION, N_WHEELS
from .config_defaults import CONTROL_RATE_HZ, MAX_PROFILE_POINTS, MAX_SPEED_RAD_S
from .control import finite
from .profile import profile_check_begin
from .protocol_defs import (
    CAP_ANGLE_PROFILES,
    CAP_CLOSED_LOOP_SPEED,
    CAP_HW_WATCHDOG,
    CAP_RT_ESTOP,
    CAP_SETTINGS,
    CAP_SYNC_OUTPUT,
    CAP_TIME_PROFILES,
    E_BAD_WHEEL,
    E_ESTOP_ACTIVE,
    E_OUT_OF_RANGE,
    E_PROFILE_INCOMPLETE,
    E_UNKNOWN_TYPE,
    EV_ESTOP_CLEARED,
    MASK_BOTH,
    MSG_CLEAR_ESTOP,
    MSG_ESTOP,
    MSG_GET_SETTINGS,
    MSG_HEARTBEAT,
    MSG_HELLO,
    MSG_RESET_SETTINGS,
    MSG_STOP,
    SETTINGS_STORED,
    WATCHDOG_MAX_MS,
    WATCHDOG_MIN_MS,
)
from .settings import fields, record_of, settings_check, settings_defaults

if TYPE_CHECKING:
    from .device import Device

CAPABILITIES_FW = (
    CAP_CLOSED_LOOP_SPEED
    | CAP_TIME_PROFILES
    | CAP_ANGLE_PROFILES
    | CAP_HW_WATCHDOG
    | CAP_RT_ESTOP
    | CAP_SYNC_OUTPUT
    | CAP_SETTINGS
)
"""What the sketch reports: closed loop, time and angle profiles, MCU watchdog, real-time ESTOP,
the sync output, the settings record."""

Result = tuple[bool, int, int]
"""``Result``: (nack, error, ACK.value or NACK.detail)."""
_OK: Result = (False, 0, 0)


def _ok(value: int) -> Result:
    return False, 0, value


def _fail(error: int, detail: int = 0) -> Result:
    return True, error, detail


def _mask_ok(mask: int) -> bool:
    return mask != 0 and mask & ~MASK_BOTH & 0xFF == 0


def _selected(mask: int) -> tuple[int, ...]:
    return tuple(i for i in range(N_WHEELS) if mask >> i & 1)


def _set_duty_or_speed(d: Device, m: p.SetDuty | p.SetSpeed, now: int) -> Result:
    if not _mask_ok(m.mask):
        return _fail(E_BAD_WHEEL)
    if d.estop.latched:
        return _fail(E_ESTOP_ACTIVE)
    speed = isinstance(m, p.SetSpeed)
    limit = MAX_SPEED_RAD_S if speed else 1.0
    v = (m[1], m[2])
    for i in _selected(m.mask):
        if not (finite(v[i]) and -limit <= v[i] <= limit):
            return _fail(E_OUT_OF_RANGE, 1 + i)
    q = d.out.events
    for i in _selected(m.mask):
        if speed:
            d.motion.set_speed(i, v[i], q, now)
        else:
            d.motion.set_duty(i, v[i], q, now)
    return _OK


def _set_pid(d: Device, m: p.SetPid) -> Result:
    if not _mask_ok(m.mask):
        return _fail(E_BAD_WHEEL)
    gains = (m.kp, m.ki, m.kd, m.kff)
    for k, g in enumerate(gains):
        if not finite(g) or g < 0.0:
            return _fail(E_OUT_OF_RANGE, 1 + k)
    for i in _selected(m.mask):
        d.motion.set_gains(i, *gains)
    return _OK


def _set_telemetry(d: Device, m: p.SetTelemetry) -> Result:
    if m.ground_truth > 1:
        return _fail(E_OUT_OF_RANGE, 1)
    d.ground_truth = m.ground_truth == 1
    cap = d.max_telemetry_hz_gt if d.ground_truth else d.max_telemetry_hz
    d.tel_n, granted = telemetry_divider(m.rate_hz, CONTROL_RATE_HZ, cap)
    d.tel_countdown = 1  # the first frame at the next tick
    return _ok(granted)


def _reset_encoders(d: Device, m: p.ResetEncoders, raw: tuple[int, int]) -> Result:
    if not _mask_ok(m.mask):
        return _fail(E_BAD_WHEEL)
    for i in _selected(m.mask):
        d.enc_offset[i] = raw[i]  # count = raw - offset is 0 from now on
        d.motion.encoder_zeroed(i)
    return _OK


def _set_watchdog(d: Device, m: p.SetWatchdog) -> Result:
    if not WATCHDOG_MIN_MS <= m.timeout_ms <= WATCHDOG_MAX_MS:
        return _fail(E_OUT_OF_RANGE, 0)
    d.host_wd.set_timeout(m.timeout_ms)
    return _OK


def _profile_begin(d: Device, m: p.ProfileBegin, now: int) -> Result:
    if m.wheel >= N_WHEELS:
        return _fail(E_BAD_WHEEL)
    e, detail = profile_check_begin(m.kind, m.n_points, m.options, m.duration_s)
    if e:
        return _fail(e, detail)
    d.motion.begin_profile(m.wheel, m.kind, m.n_points, m.options, m.duration_s, d.out.events, now)
    return _ok(MAX_PROFILE_POINTS)


def _profile_data(d: Device, m: p.ProfileData) -> Result:
    if m.wheel >= N_WHEELS:
        return _fail(E_BAD_WHEEL)
    table = d.motion.w[m.wheel].table
    e, detail = table.add(m.first_index, m.count, m.points)
    if e:
        return _fail(e, detail)
    return _ok(table.received)


def _profile_start(d: Device, m: p.ProfileStart, now: int) -> Result:
    if not _mask_ok(m.mask):
        return _fail(E_BAD_WHEEL)
    if d.estop.latched:
        return _fail(E_ESTOP_ACTIVE)
    for i in _selected(m.mask):
        table = d.motion.w[i].table
        if not table.complete():
            return _fail(E_PROFILE_INCOMPLETE, table.received)
    for i in _selected(m.mask):
        d.motion.start_profile(i, d.out.events, now)
    return _OK


def _set_sync(d: Device, m: p.SetSync) -> Result:
    if m.enable > 1:
        return _fail(E_OUT_OF_RANGE, 0)
    if m.enable:
        d.sync.enable(m.seed)
    else:
        d.sync.disable()
    return _OK


def _put_settings(d: Device, record: bytes, now: int) -> Result:
    """SET_SETTINGS and RESET_SETTINGS: checked, in force with the wheels stopped, then stored."""
    bad = settings_check(record)
    if bad >= 0:
        return _fail(E_OUT_OF_RANGE, bad)
    d.motion.idle_all(d.out.events, now)
    d.settings = record
    d.apply_settings()
    d.settings_status = SETTINGS_STORED
    d.settings_out.start(record)
    return _OK


def _execute(d: Device, f: p.Frame, now: int, raw: tuple[int, int]) -> Result:
    """``execute``: dispatch on the type (the payload's class, for the typed ones)."""
    t = f.type
    m = f.msg
    if t == MSG_HEARTBEAT:
        return _OK
    if isinstance(m, p.SetDuty | p.SetSpeed):
        return _set_duty_or_speed(d, m, now)
    if t == MSG_STOP:
        d.motion.idle_all(d.out.events, now)
        return _OK
    if t == MSG_ESTOP:
        d.estop.trigger()
        d.service_estop(now)
        return _OK
    if t == MSG_CLEAR_ESTOP:
        if d.estop.clear():
            d.out.events.push(now, EV_ESTOP_CLEARED, 0, 0)
        return _OK
    if isinstance(m, p.SetPid):
        return _set_pid(d, m)
    if isinstance(m, p.SetTelemetry):
        return _set_telemetry(d, m)
    if isinstance(m, p.ResetEncoders):
        return _reset_encoders(d, m, raw)
    if isinstance(m, p.SetWatchdog):
        return _set_watchdog(d, m)
    if isinstance(m, p.ProfileBegin):
        return _profile_begin(d, m, now)
    if isinstance(m, p.ProfileData):
        return _profile_data(d, m)
    if isinstance(m, p.ProfileStart):
        return _profile_start(d, m, now)
    if isinstance(m, p.SetSync):
        return _set_sync(d, m)
    if isinstance(m, p.SetSettings):
        return _put_settings(d, record_of(m), now)
    if t == MSG_RESET_SETTINGS:
        return _put_settings(d, settings_defaults(), now)
    return _fail(E_UNKNOWN_TYPE)  # a valid frame of a type that is not a host command


def telemetry_divider(rate_hz: int, control_rate_hz: int, max_hz: int) -> tuple[int, int]:
    """``commands_telemetry_divider``: ``(n, granted)``, telemetry every n-th tick.

    ``n = max(1, round-half-up(control / rate))``, raised to the smallest n with
    ``control / n <= max_hz``; granted ``control // n``. ``rate_hz`` 0: ``(0, 0)`` (off).
    """
    if rate_hz == 0 or max_hz == 0:
        return 0, 0
    n = max(1, (control_rate_hz + rate_hz // 2) // rate_hz)
    n = min(max(n, (control_rate_hz + max_hz - 1) // max_hz), 0xFFFF)
    return n, control_rate_hz // n


def hello_reply(d: Device, hello_seq: int) -> p.HelloReply:
    """``commands_hello_reply`` with the seq of the HELLO answered."""
    major, minor, patch = FW_VERSION
    return p.HelloReply(
        hello_seq, p.PROTOCOL_VERSION, p.SCHEMA_HASH, major, minor, patch, d.board, N_WHEELS,
        MAX_PROFILE_POINTS, fields(d.settings).counts_per_rev, CONTROL_RATE_HZ,
        d.max_telemetry_hz, d.host_wd.timeout_ms(), d.baud, d.capabilities, d.settings_status,
    )  # fmt: skip


def handle(d: Device, f: p.Frame, now_us: int, raw: tuple[int, int]) -> None:
    """``commands_handle``: feed the watchdog, dedup, execute, answer."""
    d.host_wd.feed(now_us)
    if f.type == MSG_HELLO:
        # A new session: forget the last answer and the watchdog-reset flag. Always answered.
        d.last = None
        d.mcu_wdt_reset = False
        d.out.send(hello_reply(d, f.seq))
        return
    if f.type == MSG_GET_SETTINGS:
        # Read-only and answered with SETTINGS: outside the answer memory, like HELLO.
        d.out.send(p.Settings(f.seq, *fields(d.settings)))
        return
    last = d.last
    if last is None or last[0] != f.seq or last[1] != f.type:
        nack, error, value = _execute(d, f, now_us, raw)
        last = (f.seq, int(f.type), nack, error, value)
        d.last = last
    if last[2]:
        d.out.send(p.Nack(last[0], last[1], last[3], last[4]))
    else:
        d.out.send(p.Ack(last[0], last[1], 0, last[4]))
