"""The steering matrix of docs/steering.md: goto (0.15 m, 0.10 m, 90 deg) and the 0.2 m square
at mu 0.31 and 0.35, on the virtual device and through the firmware in simavr (lockstep), with
the body's true pose or the simulated camera (``--pose camera:sim``) as the controllers' pose.

Run ``python benchmarks/measure_steering.py [--pose truth|camera]`` from the repository root (the
firmware's ELF is built as the tests build it; about real time in simavr, so several minutes).
Every number comes from the body's true pose (the harness's body, behind the device and the
camera), sampled at each telemetry frame; the cross-track error every 5 mm of travel.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "conformance"))
sys.path.insert(0, str(ROOT / "tests"))

from backends import firmware_elf  # noqa: E402
from harness_pose import HarnessRigs  # noqa: E402

from eccbridge.cli.poseopts import open_pose  # noqa: E402
from eccbridge.control.follow import CrossTrack, follow  # noqa: E402
from eccbridge.control.loop import Pose, PoseSource  # noqa: E402
from eccbridge.control.path import Path as WaypointPath  # noqa: E402
from eccbridge.control.planar import goto_pose, wrap  # noqa: E402
from eccbridge.studies.motion_table import build_motion_table  # noqa: E402
from sim_backend.model.planar_params import PlanarParams  # noqa: E402

CAMERA = "camera:sim?centre_x_m=0.1&centre_y_m=0.1&view_m=0.7"
"""The simulated camera above the square's centre, seeing all of it and the body around it."""
SQUARE = WaypointPath(((0.0, 0.0), (0.2, 0.0), (0.2, 0.2), (0.0, 0.2), (0.0, 0.0)), None, "square")


Opened = tuple[Any, PoseSource, list[Pose]]


@contextlib.contextmanager
def opened(rigs: HarnessRigs, url: str, source: str) -> Iterator[Opened]:
    """The rig, the controllers' pose source (the harness's truth or the simulated camera) and
    the true poses, one per telemetry sample."""
    rig, truth, seen = rigs.open(url)
    with rig:
        rig.add_listener(truth)  # the truth of every sample (kept in seen)
        if source == "truth":
            yield rig, truth, seen
            return
        with open_pose(rig, CAMERA, None, 0.5) as pose:
            yield rig, pose.source, seen


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pose", choices=("truth", "camera"), default="truth")
    source = parser.parse_args().pose
    elf = firmware_elf()
    rigs = HarnessRigs(setattr)
    print(f"pose source: {source}")
    print("| device | mu | goto: distance (mm) | heading (deg) | steps | time (s) "
          "| square: cross-track rms (mm) | max (mm) | end (mm) | time (s) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, extra in (("virtual", ""), ("firmware in simavr", f"&firmware={elf}")):
        for mu in (0.31, 0.35):
            table = build_motion_table(PlanarParams(mu=mu))
            url = f"sim://?lockstep=1&mu={mu}{extra}"
            t0 = time.perf_counter()
            with opened(rigs, url, source) as (rig, pose, seen):
                g = goto_pose(rig, 0.15, 0.10, math.pi / 2, table, pose_source=pose)
                rig.sleep(0.3)
                end = seen[-1]
            dist = math.hypot(end.x_m - 0.15, end.y_m - 0.10) * 1e3
            head = math.degrees(wrap(end.theta_rad - math.pi / 2))
            with opened(rigs, url, source) as (rig, pose, seen):
                f = follow(rig, SQUARE, table, pose_source=pose)
            ct = CrossTrack(SQUARE)
            for p in seen:
                ct.add(p.x_m, p.y_m)
            back = math.hypot(seen[-1].x_m, seen[-1].y_m) * 1e3
            print(f"| {name} | {mu:g} | {dist:.1f} | {head:+.1f} | {g.steps} | {g.time_s:.1f} "
                  f"| {ct.rms_m * 1e3:.1f} | {ct.max_m * 1e3:.1f} | {back:.1f} | {f.time_s:.1f} |",
                  flush=True)  # fmt: skip
            print(f"  ({time.perf_counter() - t0:.0f} s wall)", file=sys.stderr)


if __name__ == "__main__":
    main()
