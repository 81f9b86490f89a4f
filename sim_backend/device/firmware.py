"""The Arduino firmware's logic, ported line by line to Python, in single precision.

The virtual device must *behave as the firmware does*, so this module is a port, not a
re-design: every constant mirrors ``firmware/arduino/eccbridge/config.h`` and every class or
function the C++ of the same name (``control``, ``profile``, ``safety.h``, ``motion``, ``report``,
``device``, ``commands``; the sketch's ``loop()`` itself is mirrored by
:class:`sim_backend.device.core.VirtualDevice`). The firmware computes in IEEE binary32; the port
rounds after every operation (:func:`f32`) in the C++ order of evaluation and copies the bit-level
helpers (``eccb_clamp1``, ``eccb_pwm8``), so that fed the same bytes and counts it produces the
*same bytes and duties*: ``tests/test_sim_device_firmware.py`` compiles the C++ with g++ and
compares them. Keeping all of it here, and nothing else, makes re-aligning with a changed sketch
a one-file job; the C++ file each part comes from is named in its section header.
"""

from __future__ import annotations

import math
import struct
from collections import deque
from collections.abc import Callable
from typing import NamedTuple, Protocol

from eccbridge import protocol as p

# ---- config.h -----------------------------------------------------------------------------------
FW_VERSION = (0, 1, 0)
BAUD = 115200
CONTROL_RATE_HZ = 1000
CONTROL_PERIOD_US = 1_000_000 // CONTROL_RATE_HZ
SPEED_WINDOW = 16
MAX_PROFILE_POINTS = 24
WATCHDOG_MS = 500
WATCHDOG_MIN_MS = 50
WATCHDOG_MAX_MS = 10_000
ENCODER_CPR = 1920
N_WHEELS = 2
TELEMETRY_WIRE_BYTES = 56
EVENT_WIRE_BYTES = 16
TX_RESERVE = 16
"""``ECCB_TX_RESERVE`` (report.h): room kept for an answer when telemetry is queued."""
TX_RING_BYTES = 95
"""serial.cpp: a 96-slot transmit ring with one slot kept empty."""
RX_RING_BYTES = 64
"""serial.cpp: the receive ring."""


def max_telemetry_hz(baud: int, control_rate_hz: int = CONTROL_RATE_HZ) -> int:
    """``ECCB_MAX_TELEMETRY_HZ``: 80% of the line for 56-byte frames, not above the control rate."""
    return min(baud * 8 // 5600, control_rate_hz)


# ---- single precision and control.h's bit helpers ----------------------------------------------
_F32 = struct.Struct("<f")
_U32 = struct.Struct("<I")
_pack, _unpack = _F32.pack, _F32.unpack
_u32_unpack = _U32.unpack


def f32(x: float) -> float:
    """``x`` rounded to the nearest IEEE binary32 value (what a C ``float`` holds).

    One double operation followed by this rounding gives the correctly rounded float result of
    that operation (double has more than twice float's precision), so chaining ``f32`` after each
    step reproduces the C++ float arithmetic exactly. Values beyond float's range become +-inf.
    """
    try:
        return float(_unpack(_pack(x))[0])
    except OverflowError:
        return math.copysign(math.inf, x)


def bits(v: float) -> int:
    """``eccb_bits``: the binary32 representation of ``v``."""
    value: int = _u32_unpack(_pack(v))[0]
    return value


def _i32(u: int) -> int:
    return u - 0x1_0000_0000 if u & 0x8000_0000 else u


def gt0(v: float) -> bool:
    """``eccb_gt0``: v > 0 on the bits."""
    return _i32(bits(v)) > 0


def lt0(v: float) -> bool:
    """``eccb_lt0``: v < 0 on the bits."""
    return bits(v) > 0x8000_0000


def gt1(v: float) -> bool:
    """``eccb_gt1``: v > 1 on the bits (a positive NaN counts as > 1)."""
    return _i32(bits(v)) > 0x3F80_0000


def ltm1(v: float) -> bool:
    """``eccb_ltm1``: v < -1 on the bits (a negative NaN counts as < -1)."""
    return bits(v) > 0xBF80_0000


def clamp1(v: float) -> float:
    """``eccb_clamp1``: clamp to [-1, 1] on the bits."""
    return 1.0 if gt1(v) else (-1.0 if ltm1(v) else v)


def clampf(v: float, lo: float, hi: float) -> float:
    """``eccb_clampf``."""
    return lo if v < lo else (hi if v > hi else v)


def finite(v: float) -> bool:
    """``eccb_finite``: (v - v) == 0."""
    return math.isfinite(v)


def pwm8(v: float) -> int:
    """``eccb_pwm8``: round(|v| * 255) to 8 bits, in integer arithmetic on the bits."""
    b = bits(v) & 0x7FFF_FFFF
    if b >= 0x3F80_0000:
        return 255
    e = ((b >> 24) << 1 & 0xFF) | ((b >> 16 & 0xFF) >> 7)
    if e < 118:
        return 0
    m = (b & 0x7F_FFFF) | 0x80_0000
    q = (((m << 8) - m) >> 16) & 0xFFFF
    r = ((q >> (150 - e - 17)) + 1) & 0xFFFF
    return (r >> 1) & 0xFF


TWO_PI_F = f32(6.28318530718)
"""``ECCB_TWO_PI``."""
RATE_HZ_F = float(CONTROL_RATE_HZ)
DT_F = f32(1.0 / RATE_HZ_F)
"""``ECCB_DT``."""
RAD_PER_COUNT = f32(TWO_PI_F / float(ENCODER_CPR))
SPEED_SCALE = f32(f32(TWO_PI_F * RATE_HZ_F) / f32(float(ENCODER_CPR) * float(SPEED_WINDOW)))
"""``ECCB_SPEED_SCALE``: rad/s per count of difference over the window."""
COUNTS_PER_RAD_S = f32(1.0 / SPEED_SCALE)
"""``ECCB_COUNTS_PER_RAD_S``: counts of difference over the window per rad/s."""
Q8_COUNTS_PER_RAD_S = f32(COUNTS_PER_RAD_S * 256.0)
_KP_SCALE = f32(SPEED_SCALE * 262144.0)  # 2^18
_KI_SCALE = f32(SPEED_SCALE * 4194304.0)  # 2^22
MAX_SPEED_RAD_S = f32(40.0)
PID_KP, PID_KI, PID_KD, PID_KFF = f32(0.10), f32(1.00), f32(0.0), f32(0.058)


# ---- control.* ----------------------------------------------------------------------------------
class SpeedEstimator:
    """``SpeedEstimator``: counts over a sliding window of ``SPEED_WINDOW`` ticks, 16-bit history.

    It takes raw (never reset) counts, so ``RESET_ENCODERS`` does not disturb it.
    """

    __slots__ = ("diff", "hist", "idx")

    def __init__(self, raw: int) -> None:
        self.hist = [raw & 0xFFFF] * SPEED_WINDOW
        self.idx = 0
        self.diff = 0

    def update(self, raw: int) -> None:
        """One tick: the new raw count in."""
        now = raw & 0xFFFF
        du = (now - self.hist[self.idx]) & 0xFFFF
        self.diff = du if du < 0x8000 else du - 0x10000
        self.hist[self.idx] = now
        self.idx = self.idx + 1 if self.idx + 1 < SPEED_WINDOW else 0

    def w(self) -> float:
        """The speed estimate, rad/s."""
        return 0.0 if self.diff == 0 else f32(self.diff * SPEED_SCALE)


class WheelAngle:
    """``WheelAngle``: ``pos = count mod cpr`` tracked from the host's (resettable) count."""

    __slots__ = ("last", "pos")

    def __init__(self) -> None:
        self.last = 0
        self.pos = 0

    def update(self, count: int) -> None:
        """``WheelAngle::update`` (its wrap loops equal Python's floor modulo)."""
        delta = wrap_i32(count - self.last)
        self.last = count
        if delta:
            self.pos = (self.pos + delta) % ENCODER_CPR

    def rad(self) -> float:
        """``2*pi*pos/cpr``."""
        return f32(self.pos * RAD_PER_COUNT)


_Q24_ONE = 1 << 24
_TERM_LIM = 1 << 28  # 16 duty in Q24
_PROD_LIM = 1 << 30


def _gain_q(g: float) -> int:
    """``gain_q``: a gain (float, in its fixed-point scale) to an integer, rounded, <= 2^30."""
    return _PROD_LIM if not g < float(_PROD_LIM) else int(f32(g + 0.5))


def _mul_sat(e: int, g: int, lim: int) -> int:
    """``mul_sat``: ``e * g`` saturated at +-2^30 (``lim`` = 2^30 // g)."""
    return _PROD_LIM if e > lim else (-_PROD_LIM if e < -lim else e * g)


def _duty_q24(v: float) -> int:
    """``duty_q24``: a float duty to Q24, truncated toward zero, saturated at +-16."""
    if not v < 16.0:
        return _TERM_LIM
    if not v > -16.0:
        return -_TERM_LIM
    return int(v * 16777216.0)  # exact product; int() truncates toward zero as the C++ cast


def _clamp_q24(v: int) -> int:
    return _Q24_ONE if v > _Q24_ONE else (-_Q24_ONE if v < -_Q24_ONE else v)


def _q8_counts(v: float) -> int:
    """``Pid::q8_counts``: rad/s to Q8 counts per window, rounded half away from zero."""
    c = f32(v * Q8_COUNTS_PER_RAD_S)
    return int(f32(c + 0.5)) if c >= 0.0 else int(f32(c - 0.5))


class Pid:
    """``Pid``: ``u = kff*sp + kp*e + I - kd*dw/dt``, anti-windup by conditional integration.

    Fixed point as the firmware (control.h): error in Q8 counts per window, duty, integrator
    and terms in Q24, ``kp_q`` = kp*scale*2^18 (product >> 2), ``ki_q`` = ki*dt*scale*2^22
    (product >> 6), products saturated at 2^30; ``kff*sp`` and the setpoint's conversion in
    float (the firmware caches them per setpoint: the same values), the derivative (kd != 0) in
    float on the count difference. :meth:`start` makes the switch from open loop bumpless with
    ``I = duty - kff*w``.
    """

    __slots__ = (
        "have_prev", "integ", "kd_c", "kff", "ki_lim", "ki_q", "kp", "kp_lim", "kp_q",
        "prev_meas", "saturated",
    )  # fmt: skip

    def __init__(self) -> None:
        self.kp = self.kff = self.kd_c = 0.0
        self.kp_q = self.ki_q = 0
        self.kp_lim = self.ki_lim = _PROD_LIM
        self.integ = 0
        self.prev_meas = 0.0
        self.have_prev = False
        self.saturated = False
        self.set_gains(PID_KP, PID_KI, PID_KD, PID_KFF)

    def set_gains(self, kp: float, ki: float, kd: float, kff: float) -> None:
        """``Pid::set_gains``: keeps the controller state."""
        self.kp = kp
        self.kff = kff
        self.kd_c = f32(f32(kd * RATE_HZ_F) * SPEED_SCALE)
        self.kp_q = _gain_q(f32(kp * _KP_SCALE))
        self.ki_q = _gain_q(f32(f32(ki * DT_F) * _KI_SCALE))
        self.kp_lim = _PROD_LIM // self.kp_q if self.kp_q else _PROD_LIM
        self.ki_lim = _PROD_LIM // self.ki_q if self.ki_q else _PROD_LIM

    def reset(self) -> None:
        """``Pid::reset``."""
        self.integ = 0
        self.prev_meas = 0.0
        self.have_prev = False
        self.saturated = False

    def start(self, duty_in_force: float, meas: float) -> None:
        """``Pid::start``: bumpless entry into closed loop (``meas`` in rad/s)."""
        self.integ = _duty_q24(clampf(f32(duty_in_force - f32(self.kff * meas)), -1.0, 1.0))
        self.have_prev = False
        self.saturated = False

    def update(self, sp: float, diff: int) -> float:
        """``Pid::update``: the duty for setpoint ``sp`` (rad/s) and the window difference."""
        e = _q8_counts(sp) - diff * 256
        base = _duty_q24(f32(self.kff * sp)) + ((_mul_sat(e, self.kp_q, self.kp_lim) + 2) >> 2)
        if bits(self.kd_c) & 0x7FFF_FFFF:
            m = float(diff)
            if self.have_prev:
                base -= _duty_q24(f32(self.kd_c * f32(m - self.prev_meas)))
            self.prev_meas = m
            self.have_prev = True
        i_new = _clamp_q24(self.integ + ((_mul_sat(e, self.ki_q, self.ki_lim) + 32) >> 6))
        u = base + i_new
        if e > 0 if u > _Q24_ONE else (u < -_Q24_ONE and e < 0):
            u = base + self.integ  # hold I
        else:
            self.integ = i_new
        self.saturated = u >= _Q24_ONE or u <= -_Q24_ONE
        return float(_clamp_q24(u)) * 2.0**-24  # exact


class TickScheduler:
    """The diagnostics of ``TickScheduler`` (``finish``, ``clear_max``).

    Device time in the simulator is exact, so ticks are never late; a tick is an overrun when
    its measured execution exceeded the period (measured only by the real-time transports).
    """

    __slots__ = ("loop_max", "overran", "overruns")

    def __init__(self) -> None:
        self.overruns = 0
        self.loop_max = 0
        self.overran = False

    def finish(self, exec_us: int) -> None:
        """After a tick: its execution time in microseconds."""
        self.loop_max = max(self.loop_max, min(exec_us, 0xFFFF))
        if exec_us > CONTROL_PERIOD_US:
            self.overruns = (self.overruns + 1) & 0xFFFF
            self.overran = True

    def clear_max(self) -> None:
        """At every telemetry tick."""
        self.loop_max = 0
        self.overran = False


def wrap_i32(v: int) -> int:
    """A Python int as the C ``int32_t`` it wraps to."""
    return ((v + 0x8000_0000) & 0xFFFF_FFFF) - 0x8000_0000


# ---- profile.* ----------------------------------------------------------------------------------
PK_DUTY_TIME, PK_SPEED_TIME, PK_SPEED_ANGLE, PK_DUTY_ANGLE = 0, 1, 2, 3
PO_REPEAT, PO_HOLD = 0x01, 0x02
PROFILE_DATA_POINTS = 6
E_UNKNOWN_TYPE, E_BAD_WHEEL, E_OUT_OF_RANGE, E_ESTOP_ACTIVE = 1, 3, 4, 5
E_PROFILE_TOO_LONG, E_PROFILE_INCOMPLETE, E_PROFILE_ORDER, E_BAD_KIND = 6, 7, 8, 9
_MILLI_F = f32(0.001)
_UINT32_MAX = 0xFFFF_FFFF


def profile_check_begin(
    kind: int, n_points: int, options: int, duration_s: float
) -> tuple[int, int]:
    """``profile_check_begin``: ``(error, detail)``, error 0 if valid (wheel checked elsewhere)."""
    if kind > PK_DUTY_ANGLE:
        return E_BAD_KIND, 0
    if n_points == 0 or n_points > MAX_PROFILE_POINTS:
        return E_PROFILE_TOO_LONG, 0
    if options & ~(PO_REPEAT | PO_HOLD) & 0xFF:
        return E_OUT_OF_RANGE, 3
    angle = kind in (PK_SPEED_ANGLE, PK_DUTY_ANGLE)
    needs_duration = angle or bool(options & PO_REPEAT)
    if not finite(duration_s) or duration_s < 0.0 or (needs_duration and duration_s <= 0.0):
        return E_OUT_OF_RANGE, 4
    return 0, 0


class ProfileTable:
    """``ProfileTable``: one wheel's points and header; ``n_points`` 0 means no table."""

    __slots__ = ("duration_s", "kind", "n_points", "options", "received", "x", "y")

    def __init__(self) -> None:
        self.kind = 0
        self.options = 0
        self.n_points = 0
        self.received = 0
        self.duration_s = 0.0
        self.x = [0.0] * MAX_PROFILE_POINTS
        self.y = [0.0] * MAX_PROFILE_POINTS

    def complete(self) -> bool:
        """Whether every announced point has arrived."""
        return self.n_points != 0 and self.received == self.n_points

    def is_angle(self) -> bool:
        """Angle-based kinds (phase-locked)."""
        return self.kind in (PK_SPEED_ANGLE, PK_DUTY_ANGLE)

    def is_speed(self) -> bool:
        """Speed kinds (closed loop) as opposed to duty kinds."""
        return self.kind in (PK_SPEED_TIME, PK_SPEED_ANGLE)

    def begin(self, kind: int, n_points: int, options: int, duration_s: float) -> None:
        """``profile_begin``: store the header (after the check passed), no points yet."""
        self.kind = kind
        self.options = options
        self.n_points = n_points
        self.received = 0
        self.duration_s = duration_s

    def add(
        self, first_index: int, count: int, pts: tuple[tuple[float, float], ...]
    ) -> tuple[int, int]:
        """``profile_add``: one chunk, all or nothing; ``(error, detail)``, error 0 if stored."""
        if self.n_points == 0:
            return E_PROFILE_ORDER, first_index
        if count == 0 or count > PROFILE_DATA_POINTS:
            return E_OUT_OF_RANGE, 2
        if first_index != self.received:
            return E_PROFILE_ORDER, first_index
        if first_index + count > self.n_points:
            return E_OUT_OF_RANGE, 2
        angle = self.is_angle()
        ymax = MAX_SPEED_RAD_S if self.is_speed() else 1.0
        xs, ys = self.x, self.y
        for i in range(count):
            j = first_index + i
            x, y = pts[i]
            xs[j] = x  # into the slot first, checked there; `received` moves only when all pass
            ys[j] = y
            if j == 0:
                x_ok = finite(x) and (x >= 0.0 if angle else x == 0.0)
            else:
                x_ok = finite(x) and x > xs[j - 1]
            if angle and not x < TWO_PI_F:
                x_ok = False
            if not x_ok:
                return E_PROFILE_ORDER, j
            if not finite(y) or y > ymax or y < -ymax:
                return E_OUT_OF_RANGE, 4 + 2 * i + 1
        self.received += count
        return 0, 0


def profile_ticks_ceil(seconds: float) -> int:
    """``profile_ticks_ceil``: ``ceil(seconds * rate - 0.001)`` in float, clamped to uint32."""
    v = f32(f32(seconds * RATE_HZ_F) - _MILLI_F)
    if not v > 0.0:
        return 0
    if v >= 4294967040.0:
        return _UINT32_MAX
    u = int(v)
    if f32(float(u)) < v:
        u += 1
    return u


class ProfileRun:
    """``ProfileRun`` with ``profile_start``, ``profile_step`` and ``eval``: a running profile."""

    __slots__ = ("end_tick", "k", "k0", "offset", "running", "seg", "slope", "slope_seg", "span")

    def __init__(self) -> None:
        self.running = False
        self.k = 0
        self.end_tick = 0
        self.span = 0.0
        self.offset = 0.0
        self.k0 = 0
        self.seg = 0
        self.slope_seg = 0
        self.slope = 0.0

    def start(self, t: ProfileTable) -> None:
        """``profile_start`` on the complete table ``t``."""
        last_x = t.x[t.n_points - 1]
        self.running = True
        self.k = 0
        self.k0 = 0
        self.offset = 0.0
        self.seg = 0
        self.slope_seg = 0xFF
        self.slope = 0.0
        self.span = last_x
        if t.is_angle() or t.options & PO_REPEAT:
            self.end_tick = profile_ticks_ceil(t.duration_s)
        else:
            if 0.0 < t.duration_s < last_x:
                self.span = t.duration_s
            self.end_tick = profile_ticks_ceil(self.span)

    def _eval(self, t: ProfileTable, u: float, wrap: bool) -> float:
        n = t.n_points
        last = n - 1
        x, y = t.x, t.y
        if n == 1 or (not wrap and u <= x[0]):
            return y[0]
        if not wrap and u >= x[last]:
            return y[last]
        s = self.seg
        inside = x[s] <= u < x[s + 1] if s < last else s == last and (u >= x[last] or u < x[0])
        if not inside:
            if u < x[0]:
                s = last  # only with wrap: below the first point is the wrap segment
            else:
                s = 0
                while s < last and u >= x[s + 1]:
                    s += 1
            self.seg = s
        if self.slope_seg != s:
            s1 = s + 1 if s < last else 0
            dx = f32(x[s1] - x[s])
            if s == last:
                dx = f32(dx + TWO_PI_F)
            self.slope = f32(f32(y[s1] - y[s]) / dx)
            self.slope_seg = s
        d = f32(u - x[s])
        if d < 0.0:
            d = f32(d + TWO_PI_F)
        return f32(y[s] + f32(d * self.slope))

    def step(self, t: ProfileTable, angle_rad: float) -> tuple[bool, float]:
        """``profile_step``: ``(still running, value)``; the last tick gives ``(False, value)``."""
        ending = self.k >= self.end_tick
        if t.is_angle():
            v = self._eval(t, angle_rad, True)
        elif t.options & PO_REPEAT and self.span > 0.0:
            period = self.span
            tt = f32(self.offset + f32(f32(float((self.k - self.k0) & _UINT32_MAX)) * DT_F))
            if tt >= period:
                tt = f32(tt - period)
                if tt >= period:  # a period shorter than a tick
                    tt = f32(tt - f32(period * f32(float(int(f32(tt / period))))))
                if not (0.0 <= tt < period):
                    tt = 0.0
                self.offset = tt
                self.k0 = self.k
            v = self._eval(t, tt, False)
        else:
            tt = f32(f32(float(self.k)) * DT_F)
            if ending or tt > self.span:
                tt = self.span
            v = self._eval(t, tt, False)
        if ending:
            self.running = False
            return False, v
        if self.k != _UINT32_MAX:
            self.k += 1
        return True, v


# ---- motion.* -----------------------------------------------------------------------------------
MODE_IDLE, MODE_DUTY, MODE_SPEED, MODE_PROFILE = 0, 1, 2, 3
EV_BOOT, EV_HOST_TIMEOUT, EV_ESTOP, EV_ESTOP_CLEARED, EV_PROFILE_DONE, EV_PROFILE_ABORTED = range(
    1, 7
)


class EventQueue:
    """``EventQueue`` (report.h): events wait here until the transmit ring has room."""

    CAP = 4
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


class Wheel:
    """``Wheel``: one wheel's mode, commands, controller and profile."""

    __slots__ = (
        "angle", "closed", "duty_cmd", "duty_out", "est", "mode", "pid", "run", "setpoint",
        "table",
    )  # fmt: skip

    def __init__(self, raw: int) -> None:
        self.mode = MODE_IDLE
        self.closed = False
        self.duty_cmd = 0.0
        self.setpoint = 0.0
        self.duty_out = 0.0
        self.pid = Pid()
        self.est = SpeedEstimator(raw)
        self.angle = WheelAngle()
        self.table = ProfileTable()
        self.run = ProfileRun()

    def speed_setpoint(self) -> float:
        """TELEMETRY.sp: the setpoint in closed loop, else 0."""
        return self.setpoint if self.closed else 0.0

    def saturated(self) -> bool:
        """TELEMETRY flag SATURATEDi."""
        return self.closed and self.pid.saturated


class Motion:
    """``Motion``: the per-wheel state machine (IDLE / DUTY / SPEED / PROFILE) and the tick."""

    __slots__ = ("w",)

    def __init__(self, raw: tuple[int, int]) -> None:
        self.w = [Wheel(raw[i]) for i in range(N_WHEELS)]

    def _abort_profile(self, i: int, q: EventQueue, t_us: int) -> None:
        if self.w[i].run.running:
            self.w[i].run.running = False
            q.push(t_us, EV_PROFILE_ABORTED, i, 0)

    def _enter_closed(self, i: int) -> None:
        h = self.w[i]
        if not h.closed:
            h.pid.start(h.duty_out, h.est.w())
            h.closed = True

    def set_duty(self, i: int, duty: float, q: EventQueue, t_us: int) -> None:
        """Open-loop duty (validated by the caller); leaves closed loop and any profile."""
        self._abort_profile(i, q, t_us)
        h = self.w[i]
        h.mode = MODE_DUTY
        h.closed = False
        h.duty_cmd = duty
        h.setpoint = 0.0

    def set_speed(self, i: int, sp: float, q: EventQueue, t_us: int) -> None:
        """Closed-loop setpoint; bumpless from open loop, the integrator kept within it."""
        self._abort_profile(i, q, t_us)
        self._enter_closed(i)
        h = self.w[i]
        h.mode = MODE_SPEED
        h.setpoint = sp

    def idle(self, i: int, q: EventQueue, t_us: int) -> None:
        """Duty 0, not commanded, PID reset, profile aborted."""
        self._abort_profile(i, q, t_us)
        h = self.w[i]
        h.mode = MODE_IDLE
        h.closed = False
        h.duty_cmd = 0.0
        h.setpoint = 0.0
        h.pid.reset()

    def idle_all(self, q: EventQueue, t_us: int) -> None:
        """Both wheels idle."""
        for i in range(N_WHEELS):
            self.idle(i, q, t_us)

    def begin_profile(
        self, i: int, kind: int, n_points: int, options: int, duration_s: float,
        q: EventQueue, t_us: int,
    ) -> None:  # fmt: skip
        """PROFILE_BEGIN: a running profile is aborted (wheel idle), the table starts afresh."""
        if self.w[i].run.running:
            self.idle(i, q, t_us)
        self.w[i].table.begin(kind, n_points, options, duration_s)

    def start_profile(self, i: int, q: EventQueue, t_us: int) -> None:
        """PROFILE_START for one wheel with a complete table."""
        self._abort_profile(i, q, t_us)
        h = self.w[i]
        if h.table.is_speed():
            self._enter_closed(i)
            h.setpoint = h.table.y[0]
        else:
            h.closed = False
            h.setpoint = 0.0
            h.duty_cmd = h.table.y[0]
        h.mode = MODE_PROFILE
        h.run.start(h.table)

    def encoder_zeroed(self, i: int) -> None:
        """RESET_ENCODERS: the angle restarts at count 0; the speed estimate is untouched."""
        self.w[i].angle = WheelAngle()

    def profile_running(self) -> bool:
        """Whether any wheel runs a profile."""
        return self.w[0].run.running or self.w[1].run.running

    def tick(self, raw: tuple[int, int], count: list[int], q: EventQueue, t_us: int) -> None:
        """One control tick: speed estimates, profiles, PIDs; leaves ``duty_out`` per wheel."""
        for i in range(N_WHEELS):
            h = self.w[i]
            h.est.update(raw[i])
            h.angle.update(count[i])
            if h.mode == MODE_PROFILE and h.run.running:
                more, v = h.run.step(h.table, h.angle.rad())
                if h.closed:
                    h.setpoint = v
                else:
                    h.duty_cmd = v
                if not more:
                    q.push(t_us, EV_PROFILE_DONE, i, 0)
                    if h.table.options & PO_HOLD:
                        h.mode = MODE_SPEED if h.closed else MODE_DUTY
                    else:
                        h.mode = MODE_IDLE
                        h.closed = False
                        h.duty_cmd = 0.0
                        h.setpoint = 0.0
                        h.pid.reset()
            if h.closed:
                h.duty_out = h.pid.update(h.setpoint, h.est.diff)
            else:
                h.duty_out = 0.0 if h.mode == MODE_IDLE else h.duty_cmd


# ---- safety.h -----------------------------------------------------------------------------------
class HostWatchdog:
    """``HostWatchdog``: armed by the first valid frame; trips once per silence, at a tick."""

    __slots__ = ("armed", "last_us", "timeout_us", "tripped")

    def __init__(self, timeout_ms: int = WATCHDOG_MS) -> None:
        self.timeout_us = timeout_ms * 1000
        self.last_us = 0
        self.armed = False
        self.tripped = False

    def set_timeout(self, timeout_ms: int) -> None:
        """SET_WATCHDOG (validated by the caller)."""
        self.timeout_us = timeout_ms * 1000

    def timeout_ms(self) -> int:
        """The timeout as HELLO_REPLY reports it."""
        return self.timeout_us // 1000

    def feed(self, now_us: int) -> None:
        """A valid frame arrived."""
        self.last_us = now_us
        self.armed = True
        self.tripped = False

    def check(self, now_us: int) -> bool:
        """True exactly once, at the tick that trips it."""
        if not self.armed or self.tripped:
            return False
        if ((now_us - self.last_us) & 0xFFFF_FFFF) >= self.timeout_us:
            self.tripped = True
            return True
        return False


class EstopLatch:
    """``EstopLatch``: set by the receive interrupt or the parser, released by CLEAR_ESTOP."""

    __slots__ = ("acknowledged", "latched")

    def __init__(self) -> None:
        self.latched = False
        self.acknowledged = False

    def trigger(self) -> None:
        """Latch (``trigger`` and ``trigger_isr``)."""
        self.latched = True

    def take_new(self) -> bool:
        """True once per latch: the main loop's bookkeeping is due."""
        if self.latched and not self.acknowledged:
            self.acknowledged = True
            return True
        return False

    def clear(self) -> bool:
        """Release; returns whether it was latched."""
        was = self.latched
        self.latched = False
        self.acknowledged = False
        return was


# ---- report.* -----------------------------------------------------------------------------------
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


# ---- device.* and commands.* --------------------------------------------------------------------
class LinkStats(NamedTuple):
    """Receive-side counters of the UART driver and the decoder (cumulative, wrapping u16)."""

    rx_errors: int
    rx_overflows: int


def duty_q15(duty: float) -> int:
    """``duty_q15``: ``duty * 32767`` rounded half away from zero, in float."""
    v = f32(duty * 32767.0)
    return int(f32(v + 0.5)) if v >= 0.0 else int(f32(v - 0.5))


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


CAPABILITIES_FW = 0x01 | 0x02 | 0x04 | 0x10 | 0x20
"""What the sketch reports: closed loop, time and angle profiles, MCU watchdog, real-time ESTOP."""

_OK = (False, 0, 0)


def _fail(error: int, detail: int = 0) -> tuple[bool, int, int]:
    return True, error, detail


def _mask_ok(mask: int) -> bool:
    return mask != 0 and mask & ~0x03 & 0xFF == 0


def _selected(mask: int) -> tuple[int, ...]:
    return tuple(i for i in range(N_WHEELS) if mask >> i & 1)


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
        *,
        baud: int = BAUD,
        board: int = 1,
        capabilities: int = CAPABILITIES_FW,
    ) -> None:
        self.enc_offset = list(raw)
        self.count = [0] * N_WHEELS
        self.motion = Motion(raw)
        self.host_wd = HostWatchdog(WATCHDOG_MS)
        self.estop = EstopLatch()
        self.sched = TickScheduler()
        self.out = Reporter(port)
        # AnswerMemory: (seq, type, nack, error, value) of the last answered command
        self.last: tuple[int, int, bool, int, int] | None = None
        self.tel_seq = 0
        self.tel_n = 0
        self.tel_countdown = 0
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

    def boot_event(self, now_us: int) -> None:
        """``device_boot_event``: queue EVENT(BOOT) with the reset cause."""
        self.out.events.push(now_us, EV_BOOT, 0, self.reset_cause)

    def service_estop(self, now_us: int) -> None:
        """``device_service_estop``: EVENT(ESTOP) first, then every wheel idle; once per latch."""
        if self.estop.take_new():
            self.out.events.push(now_us, EV_ESTOP, 0, 0)
            self.motion.idle_all(self.out.events, now_us)

    def tick(self, t_us: int, raw: tuple[int, int], link: LinkStats) -> None:
        """``device_tick``: one control tick at ``t_us`` with the raw counts read at its start."""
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
        rx_total = (link.rx_errors + link.rx_overflows) & 0xFFFF
        flags = 0
        if self.host_wd.tripped:
            flags |= 1 << 0
        if self.estop.latched:
            flags |= 1 << 1
        if mo.profile_running():
            flags |= 1 << 2
        if self.sched.overran:
            flags |= 1 << 3
        if rx_total != self.rx_seen:
            flags |= 1 << 4
        if self.mcu_wdt_reset:
            flags |= 1 << 5
        if w0.saturated():
            flags |= 1 << 6
        if w1.saturated():
            flags |= 1 << 7
        m = p.Telemetry(
            t_us & 0xFFFF_FFFF, self.tel_seq, self.count[0], self.count[1], w0.est.w(),
            w1.est.w(), w0.speed_setpoint(), w1.speed_setpoint(), duty_q15(w0.duty_out),
            duty_q15(w1.duty_out), flags, w0.mode, w1.mode, self.sched.loop_max,
            self.sched.overruns, link.rx_errors & 0xFFFF, link.rx_overflows & 0xFFFF,
        )  # fmt: skip
        self.tel_seq = (self.tel_seq + 1) & 0xFFFF_FFFF
        if self.out.telemetry(m) and self.on_telemetry is not None:
            self.on_telemetry(t_us)
        self.sched.clear_max()
        self.rx_seen = rx_total

    # -- commands.cpp

    def hello_reply(self, hello_seq: int) -> p.HelloReply:
        """``commands_hello_reply`` with the seq of the HELLO answered."""
        major, minor, patch = FW_VERSION
        return p.HelloReply(
            hello_seq, p.PROTOCOL_VERSION, p.SCHEMA_HASH, major, minor, patch, self.board,
            N_WHEELS, MAX_PROFILE_POINTS, ENCODER_CPR, CONTROL_RATE_HZ, self.max_telemetry_hz,
            self.host_wd.timeout_ms(), self.baud, self.capabilities,
        )  # fmt: skip

    def handle(self, f: p.Frame, now_us: int, raw: tuple[int, int]) -> None:
        """``commands_handle``: feed the watchdog, dedup, execute, answer."""
        self.host_wd.feed(now_us)
        if f.type == p.MsgType.HELLO:
            self.last = None
            self.mcu_wdt_reset = False
            self.out.send(self.hello_reply(f.seq))
            return
        last = self.last
        if last is None or last[0] != f.seq or last[1] != f.type:
            nack, error, value = self._execute(f, now_us, raw)
            last = (f.seq, int(f.type), nack, error, value)
            self.last = last
        if last[2]:
            self.out.send(p.Nack(last[0], last[1], last[3], last[4]))
        else:
            self.out.send(p.Ack(last[0], last[1], 0, last[4]))

    def _execute(self, f: p.Frame, now: int, raw: tuple[int, int]) -> tuple[bool, int, int]:
        """``execute``: ``(nack, error, value or detail)``."""
        t = f.type
        m = f.msg
        q = self.out.events
        mo = self.motion
        if t == p.MsgType.HEARTBEAT:
            return _OK
        if isinstance(m, p.SetDuty | p.SetSpeed):
            if not _mask_ok(m.mask):
                return _fail(E_BAD_WHEEL)
            if self.estop.latched:
                return _fail(E_ESTOP_ACTIVE)
            speed = isinstance(m, p.SetSpeed)
            limit = MAX_SPEED_RAD_S if speed else 1.0
            v = (m[1], m[2])
            for i in _selected(m.mask):
                if not (finite(v[i]) and -limit <= v[i] <= limit):
                    return _fail(E_OUT_OF_RANGE, 1 + i)
            for i in _selected(m.mask):
                if speed:
                    mo.set_speed(i, v[i], q, now)
                else:
                    mo.set_duty(i, v[i], q, now)
            return _OK
        if t == p.MsgType.STOP:
            mo.idle_all(q, now)
            return _OK
        if t == p.MsgType.ESTOP:
            self.estop.trigger()
            self.service_estop(now)
            return _OK
        if t == p.MsgType.CLEAR_ESTOP:
            if self.estop.clear():
                q.push(now, EV_ESTOP_CLEARED, 0, 0)
            return _OK
        if isinstance(m, p.SetPid):
            if not _mask_ok(m.mask):
                return _fail(E_BAD_WHEEL)
            gains = (m.kp, m.ki, m.kd, m.kff)
            for k, g in enumerate(gains):
                if not finite(g) or g < 0.0:
                    return _fail(E_OUT_OF_RANGE, 1 + k)
            for i in _selected(m.mask):
                mo.w[i].pid.set_gains(*gains)
            return _OK
        if isinstance(m, p.SetTelemetry):
            if m.ground_truth > 1:
                return _fail(E_OUT_OF_RANGE, 1)
            self.ground_truth = m.ground_truth == 1
            cap = self.max_telemetry_hz_gt if self.ground_truth else self.max_telemetry_hz
            self.tel_n, granted = telemetry_divider(m.rate_hz, CONTROL_RATE_HZ, cap)
            self.tel_countdown = 1  # the first frame at the next tick
            return False, 0, granted
        if isinstance(m, p.ResetEncoders):
            if not _mask_ok(m.mask):
                return _fail(E_BAD_WHEEL)
            for i in _selected(m.mask):
                self.enc_offset[i] = raw[i]
                mo.encoder_zeroed(i)
            return _OK
        if isinstance(m, p.SetWatchdog):
            if not WATCHDOG_MIN_MS <= m.timeout_ms <= WATCHDOG_MAX_MS:
                return _fail(E_OUT_OF_RANGE, 0)
            self.host_wd.set_timeout(m.timeout_ms)
            return _OK
        if isinstance(m, p.ProfileBegin):
            if m.wheel >= N_WHEELS:
                return _fail(E_BAD_WHEEL)
            e, detail = profile_check_begin(m.kind, m.n_points, m.options, m.duration_s)
            if e:
                return _fail(e, detail)
            mo.begin_profile(m.wheel, m.kind, m.n_points, m.options, m.duration_s, q, now)
            return False, 0, MAX_PROFILE_POINTS
        if isinstance(m, p.ProfileData):
            if m.wheel >= N_WHEELS:
                return _fail(E_BAD_WHEEL)
            table = mo.w[m.wheel].table
            e, detail = table.add(m.first_index, m.count, m.points)
            if e:
                return _fail(e, detail)
            return False, 0, table.received
        if isinstance(m, p.ProfileStart):
            if not _mask_ok(m.mask):
                return _fail(E_BAD_WHEEL)
            if self.estop.latched:
                return _fail(E_ESTOP_ACTIVE)
            for i in _selected(m.mask):
                table = mo.w[i].table
                if not table.complete():
                    return _fail(E_PROFILE_INCOMPLETE, table.received)
            for i in _selected(m.mask):
                mo.start_profile(i, q, now)
            return _OK
        return _fail(E_UNKNOWN_TYPE)  # a valid frame of a type that is not a host command
