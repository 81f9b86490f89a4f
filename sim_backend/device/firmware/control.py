"""``control.h`` / ``control.cpp``: single precision, the bit helpers, speed estimate, PID, ticks.

The firmware computes in IEEE binary32; the port rounds after every operation (:func:`f32`) in
the C++ order of evaluation and copies the bit-level helpers (``eccb_clamp1``, ``eccb_pwm8``), so
that fed the same counts it computes the same duties bit for bit.
"""

from __future__ import annotations

import math
import struct

from .config import CONTROL_PERIOD_US
from .config_defaults import CONTROL_RATE_HZ, SPEED_WINDOW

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


class CountScale:
    """``CountScale``: what one encoder count means for the settings' counts per revolution."""

    __slots__ = ("counts_per_rad_s", "cpr", "rad_per_count", "speed_scale")

    def __init__(self, counts_per_rev: int) -> None:
        self.cpr = 0
        self.rad_per_count = self.speed_scale = self.counts_per_rad_s = 0.0
        self.set(counts_per_rev)

    def set(self, counts_per_rev: int) -> None:
        """``CountScale::set``: the expressions the compiler once folded, in float."""
        self.cpr = counts_per_rev
        c = float(counts_per_rev)
        self.rad_per_count = f32(TWO_PI_F / c)
        self.speed_scale = f32(f32(TWO_PI_F * RATE_HZ_F) / f32(c * float(SPEED_WINDOW)))
        self.counts_per_rad_s = f32(1.0 / self.speed_scale)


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

    def w(self, scale: float) -> float:
        """The speed estimate, rad/s (``scale``: :attr:`CountScale.speed_scale`)."""
        return 0.0 if self.diff == 0 else f32(self.diff * scale)


class WheelAngle:
    """``WheelAngle``: ``pos = count mod cpr`` tracked from the host's (resettable) count."""

    __slots__ = ("last", "pos")

    def __init__(self) -> None:
        self.last = 0
        self.pos = 0

    def update(self, count: int, cpr: int) -> None:
        """``WheelAngle::update`` (its wrap loops equal Python's floor modulo)."""
        delta = wrap_i32(count - self.last)
        self.last = count
        if delta:
            self.pos = (self.pos + delta) % cpr

    def rescale(self, cpr: int) -> None:
        """``WheelAngle::rescale``: new counts per revolution, ``pos`` of the last count."""
        self.pos = self.last % cpr

    def rad(self, s: CountScale) -> float:
        """``2*pi*pos/cpr``."""
        return f32(self.pos * s.rad_per_count)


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
        "prev_meas", "q8_per_rad_s", "saturated",
    )  # fmt: skip

    def __init__(self) -> None:
        """All zero, as the firmware's memset: the device sets the gains (``set_gains``)."""
        self.kp = self.kff = self.kd_c = self.q8_per_rad_s = 0.0
        self.kp_q = self.ki_q = 0
        self.kp_lim = self.ki_lim = 0
        self.integ = 0
        self.prev_meas = 0.0
        self.have_prev = False
        self.saturated = False

    def set_gains(self, kp: float, ki: float, kd: float, kff: float, s: CountScale) -> None:
        """``Pid::set_gains``: keeps the controller state; ``s`` says what a count means."""
        self.kp = kp
        self.kff = kff
        scale = s.speed_scale
        self.q8_per_rad_s = f32(s.counts_per_rad_s * 256.0)
        self.kd_c = f32(f32(kd * RATE_HZ_F) * scale)
        self.kp_q = _gain_q(f32(kp * f32(scale * 262144.0)))  # 2^18
        self.ki_q = _gain_q(f32(f32(ki * DT_F) * f32(scale * 4194304.0)))  # 2^22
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

    def q8_counts(self, v: float) -> int:
        """``Pid::q8_counts``: rad/s to Q8 counts per window, rounded half away from zero."""
        c = f32(v * self.q8_per_rad_s)
        return int(f32(c + 0.5)) if c >= 0.0 else int(f32(c - 0.5))

    def update(self, sp: float, diff: int) -> float:
        """``Pid::update``: the duty for setpoint ``sp`` (rad/s) and the window difference."""
        e = self.q8_counts(sp) - diff * 256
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
