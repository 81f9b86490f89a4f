"""Steering and the gait search through the real firmware in simavr (lockstep).

The firmware sends no ground truth (the harness has it), and the simulated camera of the
tracking issue has not landed: the pose comes from the harness's body, read when the sample
arrives, through a :data:`~eccbridge.control.loop.PoseSource`, so the controllers and the
measurement use exactly the interface a camera or UDP source plugs into.

The firmware runs at about real time in simavr (slower on a loaded machine), so the suite holds
the goto at mu 0.31 and the gait's speed; the 0.2 m square (50 s of rig time) and both friction
coefficients for both are measured by ``benchmarks/measure_steering.py`` and reported in
docs/steering.md.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from eccbridge.control.planar import goto_pose, wrap
from eccbridge.studies import optimize as opt
from eccbridge.studies.executors import LocalExecutor
from eccbridge.studies.motion_table import build_motion_table
from sim_backend.model.planar_params import PlanarParams

sys.path.insert(0, str(Path(__file__).parent / "conformance"))
from backends import firmware_elf
from harness_pose import HarnessRigs


@pytest.fixture
def firmware_rig(monkeypatch: pytest.MonkeyPatch) -> Iterator[Callable[[float], Any]]:
    """Opens ``sim://?firmware=...&lockstep=1&mu=MU``: ``(rig, pose_source, poses seen)``."""
    elf = firmware_elf()
    rigs = HarnessRigs(monkeypatch.setattr)
    yield lambda mu: rigs.open(f"sim://?firmware={elf}&lockstep=1&mu={mu}")
    rigs.close()


def test_goto_a_pose_through_the_firmware(firmware_rig: Any) -> None:
    mu = 0.31
    rig, pose, _seen = firmware_rig(mu)
    table = build_motion_table(PlanarParams(mu=mu))
    result = goto_pose(rig, 0.15, 0.10, math.radians(90.0), table, pose_source=pose)
    rig.sleep(0.3)
    final = pose(rig.latest)
    assert final is not None
    print(
        f"firmware, mu {mu}: {math.hypot(final.x_m - 0.15, final.y_m - 0.1) * 1e3:.1f} mm, "
        f"{math.degrees(wrap(final.theta_rad - math.pi / 2)):+.1f} deg, {result.steps} steps"
    )
    assert math.hypot(final.x_m - 0.15, final.y_m - 0.10) <= 0.01
    assert abs(math.degrees(wrap(final.theta_rad - math.pi / 2))) <= 5.0


def test_the_best_gait_runs_through_the_firmware_at_the_predicted_speed(
    firmware_rig: Any,
) -> None:
    with LocalExecutor(2) as ex:
        found = opt.search("pulse", "speed", PlanarParams(mu=0.31), ex, budget=6, revs=6.0,
                           warmup_revs=1.0)  # fmt: skip
    assert found.best is not None
    rig, pose, _seen = firmware_rig(0.31)
    measured = opt.measure_on_rig(rig, found.best, pose)
    print(f"firmware: predicted {found.best.speed * 1e3:.2f} mm/s, measured {measured * 1e3:.2f}")
    assert measured == pytest.approx(found.best.speed, rel=0.05)
