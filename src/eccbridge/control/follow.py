"""``follow``: drive the body along a path of waypoints with the carrot rule of
:mod:`eccbridge.control.planar`, then stop at its end (and its heading, if the path gives one).

The follower keeps its progress along the path (the body's projection near where it was), steers
for a carrot ``lookahead_m`` further on, and hands over to the goto controller for the last
waypoint: first its position, then, when the path gives one, its heading (a turn in place moves
the body's centre off the path, and that last manoeuvre is not path following). Cross-track
error: the distance from the body's centre to the path until the last waypoint is reached,
sampled every ``CROSS_TRACK_SPACING_M`` of the body's travel (so waiting does not dilute it and a
slide does not count more than its length).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from eccbridge.control.loop import STOPPED, LoopStats, Pose, Tick, WheelCommand
from eccbridge.control.motion import MotionTable
from eccbridge.control.path import Path
from eccbridge.control.planar import (
    Plan,
    PlanarGotoController,
    PlanarSettings,
    Steering,
    counts_per_rev,
    run_steering,
)
from eccbridge.errors import EccbridgeError
from eccbridge.rig import Rig

CROSS_TRACK_SPACING_M = 0.005


@dataclass
class CrossTrack:
    """Cross-track error of a trajectory, sampled every ``spacing_m`` of travel."""

    path: Path
    spacing_m: float = CROSS_TRACK_SPACING_M
    errors: list[float] | None = None
    _last: tuple[float, float] | None = None

    def add(self, x: float, y: float) -> None:
        """One pose of the trajectory."""
        if self.errors is None:
            self.errors = []
        if self._last is None or math.hypot(x - self._last[0], y - self._last[1]) >= self.spacing_m:
            self.errors.append(self.path.distance(x, y))
            self._last = (x, y)

    @property
    def rms_m(self) -> float:
        """Root mean square of the samples (0 before any)."""
        e = self.errors or []
        return math.sqrt(sum(v * v for v in e) / len(e)) if e else 0.0

    @property
    def max_m(self) -> float:
        """The largest sample."""
        return max(self.errors or [0.0])


class PathFollowController(Steering):
    """Follow a :class:`Path` with the carrot rule, then stop at its end (module notes)."""

    def __init__(
        self,
        path: Path,
        table: MotionTable,
        counts_per_rev: int,
        settings: PlanarSettings | None = None,
    ) -> None:
        super().__init__(table, counts_per_rev, settings)
        self.path = path
        self.progress_m = 0.0
        end_x, end_y = path.points[-1]
        # the end: first its position (still on the path), then, if asked, its heading
        self.arrive = PlanarGotoController(end_x, end_y, None, table, counts_per_rev, self.s)
        self.final = PlanarGotoController(
            end_x, end_y, path.final_heading_rad, table, counts_per_rev, self.s
        )
        self._stage = 0  # 0 following, 1 arriving, 2 turning to the final heading
        self.cross_track = CrossTrack(path)

    def __call__(self, tick: Tick) -> WheelCommand | None:
        if tick.pose is not None and self._stage < 2:
            p = tick.pose
            window = 4.0 * self.s.lookahead_m
            self.progress_m = self.path.progress(p.x_m, p.y_m, self.progress_m, window)
            self.cross_track.add(p.x_m, p.y_m)
        if self._stage == 1:
            command = self.arrive(tick)
            self.pose, self.t_s = self.arrive.pose, self.arrive.t_s
            if not self.arrive.done:
                return command
            if self.path.final_heading_rad is None:
                self.done = True
                return command
            self._stage = 2
        if self._stage == 2:
            command = self.final(tick)
            self.pose, self.t_s, self.done = self.final.pose, self.final.t_s, self.final.done
            return command
        return super().__call__(tick)

    @property
    def end_steps(self) -> int:
        """Steps of the two end stages."""
        return self.arrive.steps_run + self.final.steps_run

    def settle_time(self) -> float:
        return self.s.quiet_s

    def carrot(self) -> tuple[float, float]:
        """The point the follower steers for."""
        return self.path.point_at(self.progress_m + self.s.lookahead_m)

    def next_step(self, pose: Pose, counts: tuple[int, int]) -> WheelCommand | None:
        if self.progress_m + self.s.lookahead_m >= self.path.length_m:
            self._stage = 1
            return STOPPED
        gx, gy = self.carrot()
        plan = self.planner.plan_to(pose.x_m, pose.y_m, pose.theta_rad, gx, gy, None)
        far = abs(plan.drive_m) >= self.s.lookahead_m / 2
        if abs(plan.turn1_rad) < self.s.start_turn_rad and far:
            plan = Plan(0.0, plan.drive_m, 0.0, plan.cost)  # drive on while the carrot is ahead
        command = self.start_plan_step(pose, counts, plan, open_drive=True)
        return STOPPED if command is None else command

    def drive_should_end(self, x: float, y: float, theta: float, sense: float) -> bool:
        if self.progress_m + self.s.lookahead_m >= self.path.length_m:
            return True
        gx, gy = self.carrot()
        plan = self.planner.plan_to(x, y, theta, gx, gy, None)
        turn_limit = self.s.start_turn_rad + self.s.turn_hysteresis_rad
        return abs(plan.turn1_rad) >= turn_limit or sense * plan.drive_m <= 0.0

    def what(self) -> str:
        return f"the end of {self.path.name} ({self.path.length_m:.3f} m)"

    def status(self) -> str:
        return f"{self.progress_m:.3f} m along it"


@dataclass(frozen=True, slots=True)
class FollowResult:
    """How a follow ended."""

    path: Path
    start: Pose
    end: Pose
    cross_track_rms_m: float
    cross_track_max_m: float
    end_distance_m: float
    end_heading_error_rad: float
    steps: int
    time_s: float
    loop: LoopStats
    ended: EccbridgeError | None = None
    """What the device ended the run with (only with ``keep_ended``; None: it ran to its end)."""


def follow(
    rig: Rig,
    path: Path,
    table: MotionTable,
    settings: PlanarSettings | None = None,
    **loop_options: Any,
) -> FollowResult:
    """Drive the body of ``rig`` along ``path`` (pose source's frame) and stop at its end;
    ``loop_options`` go to :func:`~eccbridge.control.planar.run_steering`."""
    ctl = PathFollowController(path, table, counts_per_rev(rig), settings)
    stats, ended = run_steering(rig, ctl, **loop_options)
    assert ctl.pose is not None and ctl.start_pose is not None
    dist, head = ctl.final.errors(ctl.pose)
    return FollowResult(
        path, ctl.start_pose, ctl.pose, ctl.cross_track.rms_m, ctl.cross_track.max_m, dist, head,
        ctl.steps_run + ctl.end_steps, stats.duration_s, stats, ended,
    )  # fmt: skip
