"""The host's fixed-rate control loop on the lockstep ``sim://`` device (device time, exact)."""

from __future__ import annotations

import itertools

import pytest

from eccbridge.control import ControlLoop, LoopStats, Tick, WheelCommand, truth_pose
from eccbridge.errors import UsageError
from eccbridge.rig import Rig

LOCKSTEP = "sim://?lockstep=1"


class Scripted:
    """A fake controller: a fixed command, blocking for ``block_s`` rig seconds on some ticks."""

    def __init__(
        self, rig: Rig, command: WheelCommand | None, block_s: float = 0.0, every: int = 0
    ) -> None:
        self.rig = rig
        self.command = command
        self.block_s = block_s
        self.every = every
        self.ticks: list[Tick] = []

    def __call__(self, tick: Tick) -> WheelCommand | None:
        self.ticks.append(tick)
        if self.every and len(self.ticks) % self.every == 0:
            self.rig.sleep(self.block_s)  # a slow controller: rig time passes meanwhile
        return self.command


def test_ticks_are_scheduled_and_commands_sent_only_on_change() -> None:
    with Rig.open(LOCKSTEP) as rig:
        rig.set_telemetry(100, ground_truth=True)
        ctl = Scripted(rig, WheelCommand.duty(0.5))
        stats = ControlLoop(rig, ctl, 50.0, duration_s=1.0).run()
        assert stats.ticks == 51 and stats.missed == 0
        assert [t.index for t in ctl.ticks] == list(range(51))
        assert [round(t.t_s, 9) for t in ctl.ticks[:3]] == [0.0, 0.02, 0.04]
        assert min(stats.jitters) >= 0.0 and stats.jitter_max_s < stats.period_s
        assert stats.commands_sent == 1  # the same duty every tick: sent once
        assert ctl.ticks[-1].sample is not None and ctl.ticks[-1].pose is not None
        assert abs(ctl.ticks[-1].sample.duty0 - 0.5) < 0.01
        rig.sleep(0.05)
        assert rig.latest is not None and rig.latest.duty0 == 0.0  # stopped at the end


def test_a_slow_controller_causes_counted_missed_ticks_not_repeats() -> None:
    with Rig.open(LOCKSTEP) as rig:
        ctl = Scripted(rig, None, block_s=0.05, every=5)  # 2.5 periods every 5th tick
        stats = ControlLoop(rig, ctl, 50.0, duration_s=1.0).run()
        indices = [t.index for t in ctl.ticks]
        assert indices == sorted(set(indices))  # no tick ran twice
        gaps = sum(b - a - 1 for a, b in itertools.pairwise(indices))
        assert stats.missed == gaps > 0
        assert stats.ticks == len(ctl.ticks) == indices[-1] + 1 - stats.missed
        assert stats.jitter_max_s < stats.period_s  # the tick run after a miss is the latest due
        assert stats.jitter_mean_s > 0.0
        assert "missed" in stats.summary()


def test_wheels_stop_when_the_controller_fails() -> None:
    class Failing:
        def __init__(self) -> None:
            self.n = 0

        def __call__(self, tick: Tick) -> WheelCommand:
            self.n += 1
            if self.n == 10:
                raise RuntimeError("controller bug")
            return WheelCommand.duty(-1.0)

    with Rig.open(LOCKSTEP) as rig:
        rig.set_telemetry(100)
        loop = ControlLoop(rig, Failing(), 50.0)
        with pytest.raises(RuntimeError, match="controller bug"):
            loop.run()
        rig.sleep(0.05)
        assert rig.latest is not None and rig.latest.duty0 == 0.0
        assert rig.latest.telemetry.mode0 == 0


def test_until_ends_the_loop_and_on_tick_sees_every_tick() -> None:
    seen: list[int] = []

    def on_tick(tick: Tick, stats: LoopStats) -> None:
        seen.append(tick.index)

    with Rig.open(LOCKSTEP) as rig:
        rig.set_telemetry(100)  # bytes flowing: lockstep time advances in small steps
        stats = ControlLoop(
            rig, lambda tick: None, 100.0, until=lambda: len(seen) >= 7, on_tick=on_tick
        ).run()
    assert stats.ticks == 7 and seen == list(range(7)) and stats.commands_sent == 0


def test_bad_loop_settings_are_usage_errors() -> None:
    with Rig.open(LOCKSTEP) as rig:
        with pytest.raises(UsageError, match="loop rate"):
            ControlLoop(rig, lambda tick: None, 0.0)
        with pytest.raises(UsageError, match="duration"):
            ControlLoop(rig, lambda tick: None, 10.0, duration_s=-1.0)
    assert truth_pose(None) is None
