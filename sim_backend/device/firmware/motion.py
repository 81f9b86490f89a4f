"""``motion.h`` / ``motion.cpp``: per-wheel modes (idle, duty, speed, profile) and the tick.

Commands arrive validated (:mod:`.commands`); each tick turns the counts into a duty per wheel,
left in ``Wheel.duty_out`` for the motor outputs.
"""

from __future__ import annotations

from .config import N_WHEELS
from .config_defaults import ENCODER_CPR
from .control import CountScale, Pid, SpeedEstimator, WheelAngle
from .profile import ProfileRun, ProfileTable
from .protocol_defs import (
    EV_PROFILE_ABORTED,
    EV_PROFILE_DONE,
    MODE_DUTY,
    MODE_IDLE,
    MODE_PROFILE,
    MODE_SPEED,
    PO_HOLD,
)
from .report import EventQueue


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

    __slots__ = ("scale", "w")

    def __init__(self, raw: tuple[int, int]) -> None:
        """``Motion::init``; the device sets the counts per revolution and the gains next."""
        self.w = [Wheel(raw[i]) for i in range(N_WHEELS)]
        self.scale = CountScale(ENCODER_CPR)
        """Both wheels' encoders (the settings' counts_per_rev)."""

    def set_counts_per_rev(self, cpr: int) -> None:
        """``Motion::set_counts_per_rev``: the angles follow; set the gains again after."""
        self.scale.set(cpr)
        for h in self.w:
            h.angle.rescale(cpr)

    def set_gains(self, i: int, kp: float, ki: float, kd: float, kff: float) -> None:
        """``Motion::set_gains``: wheel ``i``'s gains at the present counts per revolution."""
        self.w[i].pid.set_gains(kp, ki, kd, kff, self.scale)

    def _abort_profile(self, i: int, q: EventQueue, t_us: int) -> None:
        if self.w[i].run.running:
            self.w[i].run.running = False
            q.push(t_us, EV_PROFILE_ABORTED, i, 0)

    def _enter_closed(self, i: int) -> None:
        h = self.w[i]
        if not h.closed:
            h.pid.start(h.duty_out, h.est.w(self.scale.speed_scale))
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
        s = self.scale
        for i in range(N_WHEELS):
            h = self.w[i]
            h.est.update(raw[i])
            h.angle.update(count[i], s.cpr)
            if h.mode == MODE_PROFILE and h.run.running:
                more, v = h.run.step(h.table, h.angle.rad(s))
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
