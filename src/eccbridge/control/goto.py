"""``goto``: drive the body to a target displacement along its axis and stop within a tolerance.

Why it works this way (the physics is the paper's model, ``docs/model.md``):

* **Sense of rotation.** The case moves because the wheel's speed varies within each revolution;
  which way depends on the sense of rotation. In the model negative duty (phi decreasing) moves the
  case towards +x. The controller starts from that known sign and *verifies it with the first
  motion*: once the body has moved ``verify_m`` since a drive began, the direction is checked, and
  if it is the wrong one the sign is flipped (once; a second contradiction is an error, since then
  the body does not follow the wheel at all). So a rig whose motor is wired the other way round
  still works, at the cost of a few millimetres.
* **Drive level.** Only open-loop duty moves the case from rest: below about |duty| 0.87 the motor
  cannot lift the eccentric over the top, the wheel rocks and the case never moves; a wheel held at
  a constant speed does not move it either. Above the threshold the case's speed grows with the
  duty (mu 0.3: about 17 mm/s at 0.88, 33 mm/s at 1). The duty falls linearly from ``drive_max``
  far away to ``drive_min`` within ``slow_zone_m`` of the target.
* **Stopping.** The case moves in slides of up to about 19 mm per revolution (mu 0.3), and after
  the motor is cut the slide under way and the eccentric's swing move it a few more millimetres.
  The motor is therefore cut when the position predicted ``lookahead_s`` ahead (from the pose's
  speed) is within half the tolerance, or past the target; then the controller waits until the
  body has been at rest for ``settle_s`` and measures.
* **Overshoot and retries.** If the body settled outside the tolerance, it must move again; but a
  wheel starting from rest makes its first slide before it can be cut, so a short correction from
  rest would overshoot again. When the error is smaller than ``runup_m`` the controller first backs
  away (drives the other way until the error is at least ``runup_m``), settles, and approaches
  again with a run-up. After ``timeout_s`` it gives up with :class:`GotoError`.

Needs a pose: the simulated device's ground truth (or, later, an external tracker through a
:data:`~eccbridge.control.loop.PoseSource`). Without one it refuses with a :class:`UsageError`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from eccbridge import protocol as p
from eccbridge.control.errors import GotoError
from eccbridge.control.loop import (
    STOPPED,
    Controller,
    ControlLoop,
    LoopStats,
    Pose,
    PoseSource,
    Tick,
    WheelCommand,
    truth_pose,
)
from eccbridge.errors import EccbridgeError, UsageError
from eccbridge.rig import HostTimeoutError, ModelStoppedError, Rig, Sample

MODEL_PLUS_X_DUTY_SIGN = -1.0
"""The sign of duty that moves the case towards +x in the paper's model (and the simulated rig)."""

NO_POSE_MESSAGE = (
    "goto needs a position source: this device sends no pose (no ground truth); use a simulated "
    "rig (sim://...) or a device with a position tracker"
)

REVERSE_SLACK_M = 0.05
"""Wrong-way travel allowed after the sense was flipped (the wheel brakes and reverses)."""

DEVICE_ENDED: tuple[type[EccbridgeError], ...] = (HostTimeoutError, ModelStoppedError)
"""The errors with which the device ends a controller's run on its own (its host watchdog, the
simulated model stopped): with ``keep_ended`` the controllers return their result so far with
``ended`` set, so that a command can print its summary before it fails, as ``run`` does."""


@dataclass(frozen=True, slots=True)
class GotoSettings:
    """Tuning of the goto controller (defaults suit the paper's rig; see the module notes)."""

    tolerance_m: float = 0.005
    timeout_s: float = 60.0
    drive_max: float = 1.0
    drive_min: float = 0.9
    slow_zone_m: float = 0.03
    lookahead_s: float = 0.03
    settle_s: float = 0.5
    runup_m: float = 0.03
    verify_m: float = 0.005
    pose_wait_s: float = 1.0
    plus_x_duty_sign: float = MODEL_PLUS_X_DUTY_SIGN

    def __post_init__(self) -> None:
        checks: list[tuple[str, float, bool, str]] = [
            ("tolerance", self.tolerance_m, self.tolerance_m > 0, "> 0 m"),
            ("timeout", self.timeout_s, self.timeout_s > 0, "> 0 s"),
            ("maximum drive", self.drive_max, 0 < self.drive_max <= 1, "in (0, 1]"),
            ("minimum drive", self.drive_min, 0 < self.drive_min <= self.drive_max,
             "in (0, maximum drive]"),
            ("slow zone", self.slow_zone_m, self.slow_zone_m > 0, "> 0 m"),
            ("lookahead", self.lookahead_s, self.lookahead_s >= 0, ">= 0 s"),
            ("settle time", self.settle_s, self.settle_s > 0, "> 0 s"),
            ("run-up", self.runup_m, self.runup_m >= 0, ">= 0 m"),
            ("verify distance", self.verify_m, self.verify_m > 0, "> 0 m"),
            ("pose wait", self.pose_wait_s, self.pose_wait_s > 0, "> 0 s"),
        ]  # fmt: skip
        for name, value, ok, need in checks:
            if not (math.isfinite(value) and ok):
                raise UsageError(f"goto: the {name} must be {need}, got {value:g}")
        if self.plus_x_duty_sign not in (-1.0, 1.0):
            raise UsageError("goto: the duty sign must be -1 or +1")


def tick_pose(tick: Tick, pose_wait_s: float, message: str) -> Pose | None:
    """The tick's pose; None while one may still come (the controller keeps the wheels
    stopped), a :class:`UsageError` with ``message`` once ``pose_wait_s`` passed without one."""
    if tick.pose is None and tick.t_s >= pose_wait_s:
        raise UsageError(message)
    return tick.pose


@dataclass(frozen=True, slots=True)
class GotoResult:
    """How a goto ended."""

    target_m: float
    start_x_m: float
    reached_m: float
    """Displacement reached, from the start position."""
    time_s: float
    revolutions: float
    approaches: int
    sign_flipped: bool
    loop: LoopStats
    ended: EccbridgeError | None = None
    """What the device ended the run with (only with ``keep_ended``; None: it ran to its end)."""

    @property
    def error_m(self) -> float:
        """Target minus reached displacement."""
        return self.target_m - self.reached_m


class GotoController:
    """The goto state machine, one :class:`Tick` at a time (see the module notes).

    States: ``settle`` (wheels off, waiting until the body has been still for ``settle_s``; then
    done, or a new approach or back-off), ``approach`` (drive towards the target, cut when the
    predicted position is close or past), ``backoff`` (drive away until a run-up is available).
    """

    def __init__(self, target_m: float, settings: GotoSettings | None = None) -> None:
        if not math.isfinite(target_m):
            raise UsageError(f"goto: the target must be a finite number, got {target_m}")
        self.target_m = target_m
        self.s = settings or GotoSettings()
        self.sign = self.s.plus_x_duty_sign
        self.state = "settle"
        self.done = False
        self.start_x: float | None = None
        self.x: float | None = None
        self.approaches = 0
        self.flips = 0
        self.t_s = 0.0
        self._still_since: float | None = None
        self._last_pose: Pose | None = None
        self._dirn = 0.0
        self._seg_start_x = 0.0
        self._verified = False
        self._verified_once = False
        self._wrong_m = 0.0

    @property
    def displacement_m(self) -> float:
        """Displacement since the start (0 before the first pose)."""
        if self.x is None or self.start_x is None:
            return 0.0
        return self.x - self.start_x

    def __call__(self, tick: Tick) -> WheelCommand | None:
        self.t_s = tick.t_s
        pose = tick_pose(tick, self.s.pose_wait_s, NO_POSE_MESSAGE)
        if pose is None:
            return STOPPED
        if self.start_x is None:
            self.start_x = pose.x_m
        self.x = pose.x_m
        if tick.t_s > self.s.timeout_s:
            raise GotoError(
                f"target {self.target_m:+.4f} m not reached within {self.s.timeout_s:g} s "
                f"(at {self.displacement_m:+.4f} m, error {self.error_m * 1e3:+.1f} mm)"
            )
        moving = self._moving(pose)
        self._last_pose = pose
        if self.state == "settle":
            return self._settle(tick.t_s, moving)
        self._verify_sense()
        if self.state == "approach":
            return self._approach(pose)
        return self._backoff()

    @property
    def error_m(self) -> float:
        """Target minus displacement."""
        return self.target_m - self.displacement_m

    def _moving(self, pose: Pose) -> bool:
        """Whether the body moves: the source's own word, else its speed, else the position."""
        if pose.still is not None:
            return not pose.still
        if pose.vx_m_s is not None:
            return abs(pose.vx_m_s) > 1e-4
        last = self._last_pose
        return last is not None and abs(pose.x_m - last.x_m) > 1e-4

    def _settle(self, t_s: float, moving: bool) -> WheelCommand:
        if moving or self._still_since is None:
            self._still_since = t_s
        if t_s - self._still_since < self.s.settle_s:
            return STOPPED
        err = self.error_m
        if abs(err) <= self.s.tolerance_m:
            self.done = True
            return STOPPED
        self._still_since = None
        if self.approaches and abs(err) < self.s.runup_m:
            self._start("backoff", -math.copysign(1.0, err))
        else:
            self._start("approach", math.copysign(1.0, err))
        return self._drive(self.s.drive_max)

    def _start(self, state: str, dirn: float) -> None:
        self.state = state
        self._dirn = dirn
        self._seg_start_x = self.displacement_m
        self._verified = self._verified_once  # the first motion decides, once
        if state == "approach":
            self.approaches += 1

    def _verify_sense(self) -> None:
        """Check the first motion of a drive against the sense intended; flip the sign once.

        After a flip the wheel first has to brake and reverse, so the body may go on the wrong
        way for a while: the check then follows the wrong-way extreme, and only more than
        ``REVERSE_SLACK_M`` of wrong-way travel after the flip is an error.
        """
        if self._verified:
            return
        moved = self.displacement_m - self._seg_start_x
        if moved * self._dirn >= self.s.verify_m:
            self._verified = self._verified_once = True
            return
        if self.flips:
            if moved * self._dirn < 0:
                self._wrong_m += -moved * self._dirn
                self._seg_start_x = self.displacement_m
            if self._wrong_m > REVERSE_SLACK_M:
                raise GotoError(
                    "the body does not follow the wheel: it moved the wrong way with both senses "
                    "of rotation"
                )
            return
        if -moved * self._dirn >= self.s.verify_m:
            self.flips += 1
            self.sign = -self.sign
            self._seg_start_x = self.displacement_m
            self._wrong_m = 0.0

    def _approach(self, pose: Pose) -> WheelCommand:
        err = self.error_m
        v = pose.vx_m_s or 0.0
        predicted = err - self.s.lookahead_s * v
        if abs(predicted) <= self.s.tolerance_m / 2 or predicted * self._dirn < 0:
            self.state = "settle"
            return STOPPED
        frac = min(1.0, abs(err) / self.s.slow_zone_m)
        return self._drive(self.s.drive_min + (self.s.drive_max - self.s.drive_min) * frac)

    def _backoff(self) -> WheelCommand:
        if abs(self.error_m) >= self.s.runup_m:
            self.state = "settle"
            return STOPPED
        return self._drive(self.s.drive_max)

    def _drive(self, level: float) -> WheelCommand:
        return WheelCommand.duty(self.sign * self._dirn * level, 0.0)


def require_pose_source(rig: Rig) -> None:
    """Refuse a device without ground truth (the only position source so far)."""
    if rig.info is None or not rig.info.has(p.Capability.GROUND_TRUTH):
        raise UsageError(NO_POSE_MESSAGE)


class Finishing(Controller, Protocol):
    """A controller that says when it is done (goto's, the planar ones)."""

    done: bool


def run_controller(
    rig: Rig,
    controller: Finishing,
    *,
    rate_hz: float = 50.0,
    telemetry_hz: int = 100,
    pose_source: PoseSource = truth_pose,
    on_tick: Callable[[Tick, LoopStats], None] | None = None,
    keep_ended: bool = False,
) -> tuple[LoopStats, EccbridgeError | None]:
    """Run ``controller`` in a :class:`ControlLoop` at ``rate_hz`` until it is done, with
    telemetry (and ground truth) at ``telemetry_hz``; the wheels end stopped. A run the device
    ends (:data:`DEVICE_ENDED`) raises, or with ``keep_ended`` returns its statistics so far and
    the error. Refuses a device without ground truth when the pose source is the ground truth."""
    if pose_source is truth_pose:
        require_pose_source(rig)
    rig.set_telemetry(telemetry_hz, ground_truth=True)
    loop = ControlLoop(
        rig,
        controller,
        rate_hz,
        pose_source=pose_source,
        until=lambda: controller.done,
        on_tick=on_tick,
    )
    try:
        return loop.run(), None
    except DEVICE_ENDED as exc:
        if not keep_ended:
            raise
        return loop.stats, exc


def goto(
    rig: Rig,
    target_m: float,
    settings: GotoSettings | None = None,
    *,
    rate_hz: float = 50.0,
    telemetry_hz: int = 100,
    pose_source: PoseSource = truth_pose,
    on_tick: Callable[[Tick, LoopStats], None] | None = None,
    keep_ended: bool = False,
) -> GotoResult:
    """Drive the body of ``rig`` to ``target_m`` from where it is now; the wheels end stopped.

    Asks for telemetry (with ground truth) at ``telemetry_hz`` and runs a :class:`GotoController`
    in a :class:`~eccbridge.control.loop.ControlLoop` at ``rate_hz``. Raises :class:`UsageError`
    without a position source and :class:`GotoError` when the target is not reached in time; a
    run the device ends raises its error, or with ``keep_ended`` returns with ``ended`` set.
    """
    controller = GotoController(target_m, settings)
    first: list[Sample] = []
    last: list[Sample] = []

    def keep(sample: Sample) -> None:
        if not first:
            first.append(sample)
        last[:] = [sample]

    rig.add_listener(keep)
    try:
        stats, ended = run_controller(
            rig, controller, rate_hz=rate_hz, telemetry_hz=telemetry_hz,
            pose_source=pose_source, on_tick=on_tick, keep_ended=keep_ended,
        )  # fmt: skip
    finally:
        rig.remove_listener(keep)
    revs = 0.0
    if first and last and rig.info is not None and rig.info.counts_per_rev:
        revs = (last[0].telemetry.enc0 - first[0].telemetry.enc0) / rig.info.counts_per_rev
    return GotoResult(
        target_m=target_m,
        start_x_m=controller.start_x if controller.start_x is not None else math.nan,
        reached_m=controller.displacement_m,
        time_s=stats.duration_s,
        revolutions=revs,
        approaches=controller.approaches,
        sign_flipped=controller.flips > 0,
        loop=stats,
        ended=ended,
    )
