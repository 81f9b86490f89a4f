"""Steering and the gait search through the real firmware in simavr (lockstep).

The firmware sends no ground truth (the harness has it). The goto steers on the simulated
camera alone (``eccbridge goto --pose camera:sim``) and is judged on the harness's body; the
gait's speed is measured with the harness's body as the pose source (a
:data:`~eccbridge.control.loop.PoseSource`, the interface the camera plugs into).

The firmware runs at about real time in simavr (slower on a loaded machine), so the suite holds
the goto at mu 0.31 and the gait's speed; the 0.2 m square (50 s of rig time) and both friction
coefficients for both, with the camera and with the harness's pose, are measured by
``benchmarks/measure_steering.py`` and reported in docs/steering.md.
"""

from __future__ import annotations

import csv
import math
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from eccbridge.cli import main
from eccbridge.control.planar import wrap
from eccbridge.studies import optimize as opt
from eccbridge.studies.executors import LocalExecutor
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


def test_goto_a_pose_through_the_firmware_on_the_simulated_camera(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    pytest.importorskip("cv2")  # the vision extra; ./dev test installs it, so this never skips
    from test_vision_live import watch_camera

    links = watch_camera(monkeypatch)
    port = f"sim://?firmware={firmware_elf()}&lockstep=1&mu=0.31"
    csv_path = tmp_path / "goto.csv"
    xy = ["--x", "0.15", "--y", "0.10", "--heading", "90"]
    args = ["goto", "--port", port, *xy, "--pose", "camera:sim", "--csv", str(csv_path)]
    res = CliRunner().invoke(main, [*args, "--no-progress"])
    assert res.exit_code == 0, res.output
    assert "simulated camera" in res.stdout and "frame-to-pose latency" in res.stdout
    device = links[0].device.inner  # the camera's tap on the firmware's harness
    assert "FirmwareDevice" in type(device).__name__
    truth = device.body.truth()  # the body itself, not what the camera said
    dist = math.hypot(truth.x_m - 0.15, truth.y_m - 0.10)
    head = math.degrees(wrap(truth.theta_rad - math.pi / 2))
    print(res.stdout, f"firmware, camera, mu 0.31: truth {dist * 1e3:.1f} mm, {head:+.1f} deg")
    assert dist <= 0.01 and abs(head) <= 5.0
    with csv_path.open() as f:
        rows = list(csv.DictReader(f))
    assert rows and {"pose_x_m", "pose_y_m", "pose_theta_rad"} <= set(rows[0])
    assert float(rows[-1]["pose_x_m"]) == pytest.approx(0.15, abs=0.01)  # the camera's, per row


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
