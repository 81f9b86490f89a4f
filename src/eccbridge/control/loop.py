"""The host's fixed-rate control loop, with the device in the loop.

Each tick the loop hands a :class:`Controller` the latest telemetry sample and, when a position
source gives one, the body's :class:`Pose`; the controller answers with a :class:`WheelCommand`
(or None to keep the one in force). The loop sends a command only when it differs from the last
one sent, because every command is a stop-and-wait exchange on a 115200-baud line and resending
an unchanged duty 100 times a second would only eat the line's budget.

Timing. The loop runs on the rig's clock (:meth:`eccbridge.rig.Rig.clock`): device time on a
lockstep ``sim://`` port, wall time otherwise, so the same code is exact in tests and correct on
hardware. It sleeps until each tick with :meth:`Rig.sleep` (a condition wait, never a busy poll;
on a lockstep port that wait is what lets device time pass). Tick ``k`` is scheduled at
``start + k * period``; its *jitter* is ``actual - scheduled``. A tick found later than one whole
period is *missed*: it is counted and skipped, and the loop runs only the latest tick that is due,
so a slow controller never causes a burst of catch-up ticks acting on stale data.

Safety. Whatever ends the loop (the controller is done, an error, Ctrl-C, a lost port), the wheels
are stopped on the way out; an error while stopping never hides the error that ended the loop.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal, Protocol

from eccbridge.errors import EccbridgeError, UsageError
from eccbridge.rig import Rig, Sample


@dataclass(frozen=True, slots=True)
class Pose:
    """Where the body is, from a position source (simulated ground truth, later a tracker).

    ``vx_m_s`` is the body's speed along x when the source knows it (ground truth does; a camera
    tracker may not), and ``still`` whether the source knows the body is at rest (ground truth's
    contact = stick); None means unknown.
    """

    t_s: float
    x_m: float
    y_m: float = 0.0
    theta_rad: float = 0.0
    vx_m_s: float | None = None
    still: bool | None = None


PoseSource = Callable[[Sample | None], Pose | None]
"""Turns the latest sample into a pose, or None when no position is known."""


def truth_pose(sample: Sample | None) -> Pose | None:
    """The simulated device's ground truth as a :class:`Pose` (None without it)."""
    if sample is None or sample.truth is None:
        return None
    g = sample.truth
    if not math.isfinite(g.x_m):
        return None
    return Pose(sample.t_s, g.x_m, g.y_m, g.theta_rad, g.vx_m_s, g.contact == 0)


@dataclass(frozen=True, slots=True)
class WheelCommand:
    """What the wheels should do: open-loop duties or closed-loop speeds (rad/s) for both."""

    kind: Literal["duty", "speed"] = "duty"
    w0: float = 0.0
    w1: float = 0.0

    @classmethod
    def duty(cls, d0: float = 0.0, d1: float = 0.0) -> WheelCommand:
        """Open-loop duties in [-1, 1]."""
        return cls("duty", d0, d1)

    @classmethod
    def speed(cls, s0: float = 0.0, s1: float = 0.0) -> WheelCommand:
        """Closed-loop speed setpoints in rad/s."""
        return cls("speed", s0, s1)

    def send(self, rig: Rig) -> None:
        """Send this command to ``rig`` (both wheels at once, one exchange)."""
        if self.kind == "duty":
            rig.set_duty(self.w0, self.w1)
        else:
            rig.set_speed(self.w0, self.w1)


STOPPED = WheelCommand.duty(0.0, 0.0)


@dataclass(frozen=True, slots=True)
class Tick:
    """What a controller sees at one tick.

    ``t_s`` is the tick's scheduled time in seconds since the loop started (rig clock); ``index``
    counts scheduled ticks, missed ones included; ``sample`` is the latest telemetry (None until
    the first arrives) and ``pose`` the position source's reading of it.
    """

    index: int
    t_s: float
    sample: Sample | None
    pose: Pose | None


class Controller(Protocol):
    """A controller: one tick in, wheel commands out (None keeps the command in force)."""

    def __call__(self, tick: Tick, /) -> WheelCommand | None: ...


@dataclass
class LoopStats:
    """Timing of one loop run: ticks run, ticks missed, jitter (actual - scheduled) in seconds."""

    period_s: float
    ticks: int = 0
    missed: int = 0
    commands_sent: int = 0
    jitter_max_s: float = 0.0
    _jitter_sum: float = 0.0
    _jitter_sq: float = 0.0
    duration_s: float = 0.0
    jitters: list[float] = field(default_factory=list, repr=False)
    keep_jitters: int = 100_000

    def record(self, jitter_s: float) -> None:
        """Count one tick run with this jitter."""
        self.ticks += 1
        self._jitter_sum += jitter_s
        self._jitter_sq += jitter_s * jitter_s
        self.jitter_max_s = max(self.jitter_max_s, jitter_s)
        if len(self.jitters) < self.keep_jitters:
            self.jitters.append(jitter_s)

    @property
    def jitter_mean_s(self) -> float:
        """Mean jitter of the ticks run (0 before any)."""
        return self._jitter_sum / self.ticks if self.ticks else 0.0

    @property
    def jitter_rms_s(self) -> float:
        """Root mean square jitter of the ticks run."""
        return math.sqrt(self._jitter_sq / self.ticks) if self.ticks else 0.0

    def summary(self) -> str:
        """One line for the end of a run."""
        return (
            f"{self.ticks} ticks at {1.0 / self.period_s:g} Hz, {self.missed} missed; "
            f"jitter mean {self.jitter_mean_s * 1e3:.2f} ms, rms {self.jitter_rms_s * 1e3:.2f} "
            f"ms, max {self.jitter_max_s * 1e3:.2f} ms; {self.commands_sent} commands sent"
        )


class ControlLoop:
    """Runs a controller at a fixed rate on a rig (see the module's notes on timing and safety).

    ``until()`` is asked after each tick; the loop ends when it holds (a controller that is done
    exposes that) or after ``duration_s``. ``on_tick(tick, stats)`` is called after each tick, for
    progress display or recording; it must be quick.
    """

    def __init__(
        self,
        rig: Rig,
        controller: Controller,
        rate_hz: float,
        *,
        pose_source: PoseSource = truth_pose,
        until: Callable[[], bool] | None = None,
        duration_s: float | None = None,
        on_tick: Callable[[Tick, LoopStats], None] | None = None,
    ) -> None:
        if not (math.isfinite(rate_hz) and 0.0 < rate_hz <= 1000.0):
            raise UsageError(f"loop rate must be in (0, 1000] Hz, got {rate_hz:g}")
        if duration_s is not None and not (duration_s > 0.0):
            raise UsageError(f"loop duration must be > 0 s, got {duration_s:g}")
        self.rig = rig
        self.controller = controller
        self.period_s = 1.0 / rate_hz
        self.pose_source = pose_source
        self.until = until
        self.duration_s = duration_s
        self.on_tick = on_tick
        self.stats = LoopStats(self.period_s)
        self.last_sent: WheelCommand | None = None

    def run(self) -> LoopStats:
        """Tick until done; the wheels are stopped on every way out. Returns the timing stats."""
        rig = self.rig
        period = self.period_s
        start = rig.clock()
        index = 0
        ended = False
        try:
            while True:
                scheduled = index * period
                if self.duration_s is not None and scheduled > self.duration_s + 1e-9:
                    break
                now = rig.clock() - start
                if now < scheduled:
                    rig.sleep(scheduled - now)
                    now = rig.clock() - start
                late = now - scheduled
                if late >= period:
                    skipped = int(late // period)
                    self.stats.missed += skipped
                    index += skipped
                    scheduled = index * period
                    late = now - scheduled
                self.stats.record(late)
                rig.check()
                sample = rig.latest
                tick = Tick(index, scheduled, sample, self.pose_source(sample))
                command = self.controller(tick)
                if command is not None and command != self.last_sent:
                    command.send(rig)
                    self.last_sent = command
                    self.stats.commands_sent += 1
                if self.on_tick is not None:
                    self.on_tick(tick, self.stats)
                index += 1
                if self.until is not None and self.until():
                    break
            ended = True
        finally:
            self.stats.duration_s = rig.clock() - start
            self._stop(raise_errors=ended)
        return self.stats

    def _stop(self, *, raise_errors: bool) -> None:
        """Stop the wheels; an error doing so is raised only if nothing else went wrong."""
        try:
            if self.rig.connected:
                self.rig.stop()
                self.last_sent = STOPPED
        except EccbridgeError:
            if raise_errors:
                raise
