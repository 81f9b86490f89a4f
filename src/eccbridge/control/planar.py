"""Steering in the plane: drive to ``(x, y, heading)`` and follow paths with both wheels.

How the rig moves (measured on the planar model, docs/steering.md): the longitudinal wheel alone
moves the case straight along its axis; the transversal wheel alone turns it about a point of the
body behind its centre (about 96 mm behind and 30 mm to the side of the turn), so a turn also
shifts the centre sideways, about 1.7 mm per degree. Running both wheels together at full duty
lifts a foot, so the controllers use one wheel at a time: four **primitives** (forward, back,
left, right), whose motion per revolution and whose coast after a cut come from a
:class:`~eccbridge.control.motion.MotionTable` (built from the planar model by
:mod:`eccbridge.studies.motion_table`, or measured).

**Plans.** From a pose, a *plan* is: turn by ``turn1``, drive ``drive`` along the new heading,
turn by ``turn2`` to the final heading. Each turn is a rotation about its primitive's turn centre,
so it moves the body's centre too, and the plan accounts for that: :func:`plan_to` solves for the
heading ``theta + turn1`` whose straight line ends exactly where the final turn must start
(one equation in one unknown: scanned on a 0.5 degree grid, refined by bisection, the cheapest
root kept; turning is weighed against driving by the time each takes).

**Cuts.** A primitive runs until the pose where the body would come to rest if its motor were cut
now (the pose, the wheel's motion until the cut reaches the motor ``latency_s`` later, and the
table's coast at that wheel angle) reaches the step's goal; never at a wheel angle where the
table says a cut lifts a foot.

* :class:`PlanarGotoController`: settle, plan, run the plan's first step, settle, plan again,
  until the pose is within the tolerances (each step from rest, where the table is exact).
* :class:`PathFollowController`: a carrot ``lookahead_m`` ahead of the body's progress along the
  path; a position-only plan to it decides between turning and driving; a drive runs on while the
  carrot stays within ``start_turn_rad`` of the heading; the last waypoint is reached with the goto
  controller (and its heading, when the path gives one).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from eccbridge.control.errors import GotoError
from eccbridge.control.goto import run_controller, tick_pose
from eccbridge.control.loop import (
    STOPPED,
    LoopStats,
    Pose,
    Tick,
    WheelCommand,
)
from eccbridge.control.motion import TAU, MotionTable, PrimitiveModel, apply_motion
from eccbridge.errors import EccbridgeError, UsageError
from eccbridge.rig import Rig

NO_POSE_MESSAGE = (
    "steering needs a position source: no pose arrives (no ground truth, no tracker); use a "
    "simulated rig (sim://...) or a pose source (--pose)"
)
STILL_M = 2e-4
STILL_RAD = math.radians(0.1)
"""Motion between two poses below which a source that cannot tell (a camera) counts as still."""
GRID_STEPS = 720
"""Plan search grid over the first turn: 0.5 degree."""


def wrap(angle_rad: float) -> float:
    """``angle_rad`` in (-pi, pi]."""
    a = math.fmod(angle_rad + math.pi, TAU)
    if a <= 0.0:
        a += TAU
    return a - math.pi


@dataclass(frozen=True, slots=True)
class PlanarSettings:
    """Tuning of the planar controllers (defaults suit the paper's rig; module notes)."""

    tolerance_m: float = 0.01
    heading_tolerance_rad: float = math.radians(5.0)
    timeout_s: float = 120.0
    settle_s: float = 0.3
    latency_s: float = 0.02
    min_turn_rad: float = math.radians(0.7)
    min_drive_m: float = 0.0015
    pose_wait_s: float = 1.0
    lookahead_m: float = 0.03
    start_turn_rad: float = math.radians(8.0)
    turn_hysteresis_rad: float = math.radians(4.0)
    quiet_s: float = 0.05

    def __post_init__(self) -> None:
        checks = [
            ("tolerance", self.tolerance_m, self.tolerance_m > 0, "> 0 m"),
            ("heading tolerance", self.heading_tolerance_rad,
             0 < self.heading_tolerance_rad < math.pi, "in (0, 180) degrees"),
            ("timeout", self.timeout_s, self.timeout_s > 0, "> 0 s"),
            ("settle time", self.settle_s, self.settle_s > 0, "> 0 s"),
            ("latency", self.latency_s, self.latency_s >= 0, ">= 0 s"),
            ("minimum turn", self.min_turn_rad, self.min_turn_rad >= 0, ">= 0"),
            ("minimum drive", self.min_drive_m, self.min_drive_m >= 0, ">= 0 m"),
            ("pose wait", self.pose_wait_s, self.pose_wait_s > 0, "> 0 s"),
            ("lookahead", self.lookahead_m, self.lookahead_m > 0, "> 0 m"),
            ("start turn", self.start_turn_rad, self.start_turn_rad > 0, "> 0"),
            ("turn hysteresis", self.turn_hysteresis_rad, self.turn_hysteresis_rad >= 0, ">= 0"),
            ("quiet time", self.quiet_s, self.quiet_s >= 0, ">= 0 s"),
        ]  # fmt: skip
        for name, value, ok, need in checks:
            if not (math.isfinite(value) and ok):
                raise UsageError(f"steering: the {name} must be {need}, got {value:g}")


# ------------------------------------------------------------------------------------- planning


@dataclass(frozen=True, slots=True)
class Plan:
    """Turn by ``turn1_rad``, drive ``drive_m`` (negative: backwards), turn by ``turn2_rad``."""

    turn1_rad: float
    drive_m: float
    turn2_rad: float
    cost: float


class Planner:
    """Plans with the turn centres of a :class:`MotionTable` (module notes)."""

    def __init__(self, table: MotionTable) -> None:
        self.table = table
        self.centre_left = table["left"].turn_centre()
        self.centre_right = table["right"].turn_centre()
        fwd = table["forward"].per_rev.dx_m
        turn = abs(table["left"].per_rev.dtheta_rad)
        self.turn_weight_m_per_rad = fwd / turn  # metres driven in the time of one radian
        self.step_cost_m = fwd  # a start from rest costs about one revolution

    def turn_shift(self, theta_rad: float, delta_rad: float) -> tuple[float, float]:
        """World displacement of the body's centre by a turn of ``delta`` from heading ``theta``:
        ``(R(theta) - R(theta + delta)) c`` for the turn centre c of that sense."""
        cx, cy = self.centre_left if delta_rad > 0 else self.centre_right
        c0, s0 = math.cos(theta_rad), math.sin(theta_rad)
        c1, s1 = math.cos(theta_rad + delta_rad), math.sin(theta_rad + delta_rad)
        return (c0 - c1) * cx - (s0 - s1) * cy, (s0 - s1) * cx + (c0 - c1) * cy

    def plan_to(
        self,
        x: float,
        y: float,
        theta: float,
        gx: float,
        gy: float,
        heading: float | None,
        slack_m: float = 0.0,
        min_turn: float = 0.0,
        min_drive: float = 0.0,
    ) -> Plan:
        """The cheapest plan from pose ``(x, y, theta)`` to ``(gx, gy)`` (and ``heading``) that
        misses the goal sideways by at most ``slack_m`` (exact roots are always candidates).

        Each step at least ``min_turn`` / ``min_drive`` long costs a wheel's start from rest on
        top of its length (:attr:`step_cost_m`), so plans with fewer steps win.
        """

        def residual(delta: float) -> tuple[float, float, float]:
            tha = theta + delta
            sx, sy = self.turn_shift(theta, delta)
            qx, qy, turn2 = gx, gy, 0.0
            if heading is not None:
                turn2 = wrap(heading - tha)
                fx, fy = self.turn_shift(tha, turn2)
                qx, qy = gx - fx, gy - fy
            rx, ry = qx - x - sx, qy - y - sy
            c, s = math.cos(tha), math.sin(tha)
            return c * ry - s * rx, c * rx + s * ry, turn2

        w = self.turn_weight_m_per_rad
        step_cost = self.step_cost_m
        best: Plan | None = None

        def consider(delta: float, f: float, drive: float, turn2: float) -> None:
            nonlocal best
            if abs(f) <= max(slack_m, 1e-6):
                steps = sum(
                    (abs(delta) >= min_turn, abs(drive) >= min_drive, abs(turn2) >= min_turn)
                )
                cost = w * (abs(delta) + abs(turn2)) + abs(drive) + abs(f) + steps * step_cost
                if best is None or cost < best.cost:
                    best = Plan(delta, drive, turn2, cost)

        deltas = [-math.pi + TAU * k / GRID_STEPS for k in range(GRID_STEPS + 1)]
        prev_d, prev_f = deltas[0], residual(deltas[0])[0]
        for d in deltas[1:]:
            f, drive, turn2 = residual(d)
            consider(d, f, drive, turn2)
            if prev_f * f < 0.0:
                lo, hi, flo = prev_d, d, prev_f
                for _ in range(40):
                    mid = 0.5 * (lo + hi)
                    fm = residual(mid)[0]
                    if (fm < 0.0) == (flo < 0.0):
                        lo, flo = mid, fm
                    else:
                        hi = mid
                root = 0.5 * (lo + hi)
                consider(root, *residual(root))  # the jump of turn2 at +-pi is no root: f large
            prev_d, prev_f = d, f
        if best is None:  # pragma: no cover - a straight line through the goal always exists
            raise GotoError("steering: no plan found")
        return best


# ------------------------------------------------------------------------------------ execution


@dataclass
class Step:
    """One primitive run towards a goal: a heading (turns) or a point on the line (drives)."""

    primitive: PrimitiveModel
    count0: int
    goal_heading: float = 0.0
    goal_x: float = 0.0
    goal_y: float = 0.0
    axis: tuple[float, float] = (1.0, 0.0)
    open_ended: bool = False
    """A follower's drive: it also stops when the carrot turns away."""


class Steering:
    """What both controllers share: pose bookkeeping, running a step, cuts, settling."""

    def __init__(
        self, table: MotionTable, counts_per_rev: int, settings: PlanarSettings | None
    ) -> None:
        if counts_per_rev <= 0:
            raise UsageError("steering: the encoders' counts per revolution must be > 0")
        self.table = table
        self.planner = Planner(table)
        self.cpr = counts_per_rev
        self.s = settings or PlanarSettings()
        self.done = False
        self.t_s = 0.0
        self.pose: Pose | None = None
        self.start_pose: Pose | None = None
        self.step: Step | None = None
        self.steps_run = 0
        self._quiet_since: float | None = None
        self._last_pose: Pose | None = None

    # -- the tick

    def __call__(self, tick: Tick) -> WheelCommand | None:
        self.t_s = tick.t_s
        pose = tick_pose(tick, self.s.pose_wait_s, NO_POSE_MESSAGE)
        if pose is None:
            return STOPPED
        if self.start_pose is None:
            self.start_pose = pose
        self.pose = pose
        if tick.t_s > self.s.timeout_s:
            raise GotoError(f"{self.what()} not reached within {self.s.timeout_s:g} s "
                            f"({self.status()})")  # fmt: skip
        counts, speeds = self._wheels(tick)
        if self.step is not None:
            if self._keep_running(pose, counts, speeds):
                return None
            self.step = None
            self._quiet_since = None
            return STOPPED
        if not self._quiet(tick.t_s, pose, speeds):
            return STOPPED
        return self.next_step(pose, counts)

    def _wheels(self, tick: Tick) -> tuple[tuple[int, int], tuple[float, float]]:
        if tick.sample is None:
            return (0, 0), (0.0, 0.0)
        t = tick.sample.telemetry
        return (t.enc0, t.enc1), (t.w0_rad_s, t.w1_rad_s)

    def _quiet(self, t_s: float, pose: Pose, speeds: tuple[float, float]) -> bool:
        """Whether the body has been at rest with both wheels nearly still for the settle time.

        At rest: the pose source's own word (ground truth: the contact sticks), else no more
        than :data:`STILL_M` (or :data:`STILL_RAD`) of motion since the last pose."""
        last, self._last_pose = self._last_pose, pose
        if pose.still is not None:
            moving = not pose.still
        else:
            moving = last is None or (
                math.hypot(pose.x_m - last.x_m, pose.y_m - last.y_m) > STILL_M
                or abs(wrap(pose.theta_rad - last.theta_rad)) > STILL_RAD
            )
        moving = moving or any(abs(w) > 1.0 for w in speeds)
        if moving or self._quiet_since is None:
            self._quiet_since = t_s
        return t_s - self._quiet_since >= self.settle_time()

    def settle_time(self) -> float:
        """How long the body must be quiet before the next step."""
        return self.s.settle_s

    # -- steps

    def start(
        self,
        name: str,
        pose: Pose,
        counts: tuple[int, int],
        *,
        heading: float = 0.0,
        point: tuple[float, float] = (0.0, 0.0),
        open_ended: bool = False,
    ) -> WheelCommand:
        """Start primitive ``name`` towards a heading (turns) or a point (drives)."""
        prim = self.table[name]
        axis = (math.cos(pose.theta_rad), math.sin(pose.theta_rad))
        self.step = Step(prim, counts[prim.wheel], heading, point[0], point[1], axis, open_ended)
        self.steps_run += 1
        return WheelCommand.duty(prim.duty0, prim.duty1)

    def predicted_stop(
        self, pose: Pose, counts: tuple[int, int], speeds: tuple[float, float]
    ) -> tuple[float, float, float, bool]:
        """Where the body comes to rest if the running step's motor is cut now, and whether a
        cut is safe there."""
        step = self.step
        assert step is not None
        prim = step.primitive
        turned = abs(counts[prim.wheel] - step.count0) * TAU / self.cpr
        lead = abs(speeds[prim.wheel]) * self.s.latency_s
        m = prim.stop_after(turned, lead)
        x, y, th = apply_motion(pose.x_m, pose.y_m, pose.theta_rad, m)
        return x, y, th, prim.safe_at(turned + lead)

    def _keep_running(
        self, pose: Pose, counts: tuple[int, int], speeds: tuple[float, float]
    ) -> bool:
        step = self.step
        assert step is not None
        x, y, th, safe = self.predicted_stop(pose, counts, speeds)
        if step.primitive.name in ("left", "right"):
            sense = 1.0 if step.primitive.name == "left" else -1.0
            arrived = sense * wrap(step.goal_heading - th) <= 0.0
        else:
            ax, ay = step.axis
            sense = 1.0 if step.primitive.name == "forward" else -1.0
            if step.open_ended:
                arrived = self.drive_should_end(x, y, th, sense)
            else:
                arrived = sense * ((step.goal_x - x) * ax + (step.goal_y - y) * ay) <= 0.0
        return not (arrived and safe)

    def drive_should_end(self, x: float, y: float, theta: float, sense: float) -> bool:
        """For open-ended drives (``sense`` +1 forward, -1 back): whether to end the drive when
        the body would stop at ``(x, y, theta)`` (the follower's carrot)."""
        return True

    def start_plan_step(
        self, pose: Pose, counts: tuple[int, int], plan: Plan, *, open_drive: bool = False
    ) -> WheelCommand | None:
        """Start the first step of ``plan`` that is not negligible (None: nothing to do)."""
        th = pose.theta_rad
        if abs(plan.turn1_rad) >= self.s.min_turn_rad:
            name = "left" if plan.turn1_rad > 0 else "right"
            return self.start(name, pose, counts, heading=th + plan.turn1_rad)
        if abs(plan.drive_m) >= self.s.min_drive_m:
            name = "forward" if plan.drive_m > 0 else "back"
            goal = (pose.x_m + plan.drive_m * math.cos(th), pose.y_m + plan.drive_m * math.sin(th))
            return self.start(name, pose, counts, point=goal, open_ended=open_drive)
        if abs(plan.turn2_rad) >= self.s.min_turn_rad:
            name = "left" if plan.turn2_rad > 0 else "right"
            return self.start(name, pose, counts, heading=th + plan.turn2_rad)
        return None

    # -- for subclasses

    def next_step(self, pose: Pose, counts: tuple[int, int]) -> WheelCommand | None:
        """Decide what to do from rest."""
        raise NotImplementedError

    def what(self) -> str:
        """The goal, for messages."""
        raise NotImplementedError

    def status(self) -> str:
        """Where things stand, for messages."""
        raise NotImplementedError


def check_target(x_m: float, y_m: float, heading_rad: float | None) -> None:
    """Refuse a target that is not finite (:class:`UsageError`)."""
    for name, v in (("x", x_m), ("y", y_m), ("heading", heading_rad or 0.0)):
        if not math.isfinite(v):
            raise UsageError(f"goto: the target {name} must be a finite number, got {v}")


class PlanarGotoController(Steering):
    """Drive to ``(x, y)`` (world, metres) and optionally a heading; the module notes say how."""

    def __init__(
        self,
        x_m: float,
        y_m: float,
        heading_rad: float | None,
        table: MotionTable,
        counts_per_rev: int,
        settings: PlanarSettings | None = None,
    ) -> None:
        check_target(x_m, y_m, heading_rad)
        super().__init__(table, counts_per_rev, settings)
        self.x_m, self.y_m, self.heading_rad = x_m, y_m, heading_rad

    def errors(self, pose: Pose | None = None) -> tuple[float, float]:
        """Distance to the target (m) and heading error (rad, 0 without a target heading)."""
        p = pose or self.pose
        if p is None:
            return math.inf, math.inf
        dist = math.hypot(self.x_m - p.x_m, self.y_m - p.y_m)
        head = 0.0 if self.heading_rad is None else wrap(self.heading_rad - p.theta_rad)
        return dist, head

    def within(self, pose: Pose) -> bool:
        """Whether ``pose`` is within both tolerances."""
        dist, head = self.errors(pose)
        return dist <= self.s.tolerance_m and abs(head) <= self.s.heading_tolerance_rad

    def next_step(self, pose: Pose, counts: tuple[int, int]) -> WheelCommand | None:
        if self.within(pose):
            self.done = True
            return STOPPED
        plan = self.planner.plan_to(
            pose.x_m,
            pose.y_m,
            pose.theta_rad,
            self.x_m,
            self.y_m,
            self.heading_rad,
            self.s.tolerance_m / 4,
            self.s.min_turn_rad,
            self.s.min_drive_m,
        )
        command = self.start_plan_step(pose, counts, plan)
        if command is None:  # every step below its minimum, yet outside the tolerance
            dist, head = self.errors(pose)
            if abs(head) > self.s.heading_tolerance_rad:
                name = "left" if head > 0 else "right"
                return self.start(name, pose, counts, heading=pose.theta_rad + head)
            heading = math.atan2(self.y_m - pose.y_m, self.x_m - pose.x_m)
            along = math.cos(heading - pose.theta_rad) * dist
            name = "forward" if along >= 0 else "back"
            return self.start(name, pose, counts, point=(self.x_m, self.y_m))
        return command

    def what(self) -> str:
        head = "" if self.heading_rad is None else f", {math.degrees(self.heading_rad):.1f} deg"
        return f"target ({self.x_m:+.4f} m, {self.y_m:+.4f} m{head})"

    def status(self) -> str:
        dist, head = self.errors()
        return f"{dist * 1e3:.1f} mm and {math.degrees(head):+.1f} deg away"


@dataclass(frozen=True, slots=True)
class PoseResult:
    """How a planar goto ended (poses as the pose source saw them)."""

    target_x_m: float
    target_y_m: float
    target_heading_rad: float | None
    start: Pose
    end: Pose
    distance_m: float
    heading_error_rad: float
    steps: int
    time_s: float
    loop: LoopStats
    ended: EccbridgeError | None = None
    """What the device ended the run with (only with ``keep_ended``; None: it ran to its end)."""


def run_steering(
    rig: Rig, controller: Steering, **loop_options: Any
) -> tuple[LoopStats, EccbridgeError | None]:
    """:func:`~eccbridge.control.goto.run_controller` for a planar controller; with
    ``keep_ended`` a run the device ended returns only if the controller has seen a pose
    (without one there is nothing to summarise)."""
    stats, ended = run_controller(rig, controller, **loop_options)
    if ended is not None and controller.pose is None:
        raise ended
    return stats, ended


def counts_per_rev(rig: Rig) -> int:
    """The encoders' resolution of an open rig."""
    if rig.info is None:
        raise UsageError("steering: the rig is not open")
    return rig.info.counts_per_rev


def goto_pose(
    rig: Rig,
    x_m: float,
    y_m: float,
    heading_rad: float | None,
    table: MotionTable,
    settings: PlanarSettings | None = None,
    **loop_options: Any,
) -> PoseResult:
    """Drive the body of ``rig`` to ``(x_m, y_m)`` (and ``heading_rad``) in the pose source's
    frame; raises :class:`GotoError` after the timeout. ``loop_options`` go to
    :func:`run_steering` (rate, telemetry, pose source, progress callback)."""
    ctl = PlanarGotoController(x_m, y_m, heading_rad, table, counts_per_rev(rig), settings)
    stats, ended = run_steering(rig, ctl, **loop_options)
    assert ctl.pose is not None and ctl.start_pose is not None
    dist, head = ctl.errors()
    return PoseResult(
        x_m, y_m, heading_rad, ctl.start_pose, ctl.pose, dist, head, ctl.steps_run,
        stats.duration_s, stats, ended,
    )  # fmt: skip
