"""The goto controller on the lockstep simulated rig: both sides, two friction coefficients."""

from __future__ import annotations

import pytest

from eccbridge.control import GotoError, GotoSettings, goto
from eccbridge.errors import UsageError
from eccbridge.rig import Rig


@pytest.mark.parametrize("mu", [0.3, 0.52])
@pytest.mark.parametrize("target", [0.05, -0.05])
def test_goto_reaches_targets_on_both_sides(mu: float, target: float) -> None:
    with Rig.open(f"sim://?lockstep=1&mu={mu}") as rig:
        result = goto(rig, target)
        assert abs(result.error_m) <= 0.005
        assert rig.latest is not None and rig.latest.truth is not None
        assert abs(rig.latest.truth.x_m - result.start_x_m - target) <= 0.005  # the device agrees
        # negative duty (phi decreasing) moves the case towards +x: the model's sign held
        assert result.revolutions * target < 0 and not result.sign_flipped
        assert result.loop.ticks > 0 and result.loop.missed == 0
        rig.sleep(0.05)
        assert rig.latest.duty0 == 0.0  # wheels stopped at the end


def test_a_wrong_initial_sign_is_caught_by_the_first_motion() -> None:
    with Rig.open("sim://?lockstep=1") as rig:
        result = goto(rig, 0.04, GotoSettings(plus_x_duty_sign=1.0))
        assert result.sign_flipped and abs(result.error_m) <= 0.005


def test_gives_up_after_the_timeout_with_wheels_stopped() -> None:
    with Rig.open("sim://?lockstep=1") as rig:
        with pytest.raises(GotoError, match=r"not reached within 1 s"):
            goto(rig, 0.3, GotoSettings(timeout_s=1.0))
        rig.sleep(0.05)
        assert rig.latest is not None and rig.latest.duty0 == 0.0


def test_no_pose_is_refused() -> None:
    with (
        Rig.open("sim://?lockstep=1") as rig,
        pytest.raises(UsageError, match="goto needs a position source"),
    ):
        goto(rig, 0.05, pose_source=lambda sample: None)


def test_bad_settings_are_refused() -> None:
    with pytest.raises(UsageError, match="tolerance must be > 0"):
        GotoSettings(tolerance_m=-0.001)
    with pytest.raises(UsageError, match="minimum drive"):
        GotoSettings(drive_min=1.0, drive_max=0.95)
