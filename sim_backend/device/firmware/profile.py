"""``profile.h`` / ``profile.cpp``: profile tables and the profile executor (spec §4.1).

A wheel's table is uploaded in chunks, checked point by point, then followed tick by tick:
duty or speed against time (optionally repeating) or against the wheel's own angle.
"""

from __future__ import annotations

from .config_defaults import MAX_PROFILE_POINTS, MAX_SPEED_RAD_S
from .control import DT_F, RATE_HZ_F, TWO_PI_F, f32, finite
from .protocol_defs import (
    E_BAD_KIND,
    E_OUT_OF_RANGE,
    E_PROFILE_ORDER,
    E_PROFILE_TOO_LONG,
    PK_DUTY_ANGLE,
    PK_SPEED_ANGLE,
    PK_SPEED_TIME,
    PO_HOLD,
    PO_REPEAT,
    PROFILE_DATA_POINTS,
)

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
