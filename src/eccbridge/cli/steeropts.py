"""Options and helpers shared by the control-loop commands (``goto``, ``follow``).

The motion table the controllers plan with (:mod:`eccbridge.control.motion`) is either a TOML
file (``--motion-table``) or built from the planar model for the port's parameters (a
``sim://`` URL's ``mu=...``, then ``--model-param NAME=VALUE``), cached per parameter set. The
Rerun recording, the pose source and the CSV are attached around the run (:func:`session`); a
run the device ends on its own (the simulated model stopped, its host watchdog) prints its
summary with an ``ended:`` line and then fails with that error's exit code (:func:`finish`), as
``run`` does.
"""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import click

from eccbridge import protocol as p
from eccbridge.cli.output import Report
from eccbridge.cli.poseopts import OpenedPose, open_pose, pose_options
from eccbridge.cli.recordopts import RecordingRequest, start_recording, stop_recording
from eccbridge.cli.values import FiniteFloat
from eccbridge.control.goto import require_pose_source
from eccbridge.control.loop import LoopStats, Tick
from eccbridge.control.motion import MotionTable, load_motion_table
from eccbridge.control.planar import PlanarSettings
from eccbridge.errors import EccbridgeError, UsageError
from eccbridge.recording import CsvWriter
from eccbridge.rig import Rig
from eccbridge.vision.sources import parse_pose

F = TypeVar("F", bound=Callable[..., Any])

PROGRESS_EVERY_S = 0.5
"""Seconds of rig time between two progress lines."""


def steering_options(func: F) -> F:
    """The options every steering command has: tolerances, timing, the motion table."""
    options = [
        click.option("--heading-tolerance", "heading_tolerance_deg", type=FiniteFloat(),
                     default=5.0, show_default=True,
                     help="Stop within this many degrees of the heading."),
        click.option("--latency", "latency_s", type=FiniteFloat(), default=0.02,
                     show_default=True,
                     help="Seconds from a pose reading to the motor (sample age + command)."),
        click.option("--motion-table", "table_path", type=click.Path(dir_okay=False,
                     path_type=Path), default=None,
                     help="A motion table TOML (default: built from the planar model for the "
                     "port's parameters and cached)."),
        click.option("--model-param", "model_params", multiple=True, metavar="NAME=VALUE",
                     help="A planar-model parameter for the motion table (repeatable; a sim:// "
                     "URL's own parameters are used first)."),
    ]  # fmt: skip
    for option in reversed(options):
        func = option(func)
    return func


def _check_rate(_ctx: click.Context, _param: click.Parameter, rate_hz: float) -> float:
    if not 1 <= rate_hz <= 1000:  # slower, a tick would outlast the timeout and the settling
        raise click.BadParameter(f"--rate must be in [1, 1000] Hz, got {rate_hz:g}")
    return rate_hz


def run_options(func: F) -> F:
    """``--rate``, ``--csv``, ``--no-progress`` and the pose source's options (``--pose``,
    ``--calib``, ``--pose-lost``) of the rig's control-loop commands."""
    func = pose_options(func)
    options = [
        click.option("--rate", "rate_hz", type=FiniteFloat(), default=50.0, callback=_check_rate,
                     show_default=True,
                     help="Control loop rate in Hz (telemetry: max(100, rate))."),
        click.option("--csv", "csv_path", type=click.Path(dir_okay=False, path_type=Path),
                     default=None, help="Write every telemetry row to this CSV file."),
        click.option("--no-progress", is_flag=True, help="No progress lines on standard error."),
    ]  # fmt: skip
    for option in reversed(options):
        func = option(func)
    return func


def planar_settings(
    *,
    tolerance_m: float,
    heading_tolerance_deg: float,
    timeout_s: float,
    latency_s: float,
    **more: float,
) -> PlanarSettings:
    """Settings from the command line (degrees turned into radians), validated."""
    if not (math.isfinite(heading_tolerance_deg) and 0 < heading_tolerance_deg < 180):
        raise UsageError(
            f"--heading-tolerance must be in (0, 180) degrees, got {heading_tolerance_deg:g}"
        )
    return PlanarSettings(
        tolerance_m=tolerance_m,
        heading_tolerance_rad=math.radians(heading_tolerance_deg),
        timeout_s=timeout_s,
        latency_s=latency_s,
        **more,
    )


def motion_table(port: str, table_path: Path | None, model_params: tuple[str, ...]) -> MotionTable:
    """The table for ``port``: the file, or the planar model's (module notes)."""
    if table_path is not None:
        if model_params:
            raise UsageError("--model-param has no effect with --motion-table: give one of them")
        return load_motion_table(table_path)
    from eccbridge.studies.motion_table import build_motion_table, params_for_port

    params = params_for_port(port, model_params)
    return build_motion_table(params)


def progress_printer(
    what: str, no_progress: bool, where: Callable[[Tick], str]
) -> Callable[[Tick, LoopStats], None]:
    """An ``on_tick`` that prints one line on stderr every :data:`PROGRESS_EVERY_S`."""
    shown = [-PROGRESS_EVERY_S]

    def progress(tick: Tick, stats: LoopStats) -> None:
        at = "no pose yet" if tick.pose is None else where(tick)  # every tick: it may keep state
        if no_progress or tick.t_s - shown[0] < PROGRESS_EVERY_S:
            return
        shown[0] = tick.t_s
        click.echo(
            f"{what}: t {tick.t_s:6.2f} s, {at}, {stats.ticks} ticks, {stats.missed} missed",
            file=sys.stderr,
        )

    return progress


def pose_at(tick: Tick) -> str:
    """The pose of a tick for progress lines."""
    pose = tick.pose
    assert pose is not None
    return f"at ({pose.x_m:+.4f} m, {pose.y_m:+.4f} m, {math.degrees(pose.theta_rad):+.1f} deg)"


@dataclass
class Session:
    """What a steering command's run has open: its CSV (``[csv]`` or ``[]``) and pose source."""

    csv: list[CsvWriter]
    pose: OpenedPose

    def add_tail(self, report: Report, loop: LoopStats, ended: EccbridgeError | None) -> None:
        """The facts every summary ends with: the loop, the CSV, the pose source, and what the
        device ended the run with (``ended:``, as ``run`` says it)."""
        rate_hz = 1.0 / loop.period_s
        report.add(
            "loop",
            {"ticks": loop.ticks, "rate_hz": rate_hz, "missed": loop.missed,
             "commands_sent": loop.commands_sent},
            f"ticks: {loop.ticks} at {rate_hz:g} Hz, {loop.missed} missed, "
            f"{loop.commands_sent} commands sent",
        )  # fmt: skip
        jitter = (loop.jitter_mean_s, loop.jitter_rms_s, loop.jitter_max_s)
        report.add(
            "jitter_s",
            dict(zip(("mean", "rms", "max"), jitter, strict=True)),
            "jitter: mean {:.2f} ms, rms {:.2f} ms, max {:.2f} ms".format(
                *(j * 1e3 for j in jitter)
            ),
        )
        for c in self.csv:
            report.add("csv", {"path": c.path, "rows": c.rows}, f"csv: {c.path} ({c.rows} rows)")
        report.add("pose", self.pose.label)
        report.add_lines("pose_summary", self.pose.summary_lines())
        if ended is not None:
            report.add("ended", str(ended), f"ended: {ended}")


@contextlib.contextmanager
def session(
    rig: Rig,
    csv_path: Path | None,
    recording: RecordingRequest,
    meta: dict[str, str],
    pose_args: tuple[str, Path | None, float],
) -> Iterator[Session]:
    """The recordings (``--save``, ``--mcap``, ...), the pose source (``--pose``, ``--calib``,
    ``--pose-lost``) and the CSV (with the pose source's columns) attached for the run,
    detached and closed after it."""
    assert rig.info is not None
    pose_text, calib_path, pose_lost_s = pose_args
    if parse_pose(pose_text).kind == "truth":
        require_pose_source(rig)  # before anything is written
    csv: CsvWriter | None = None
    recorders = None
    try:
        recorders = start_recording(rig, recording, meta)
        logger = recorders.rerun if recorders is not None else None
        with open_pose(
            rig, pose_text, calib_path, pose_lost_s, recording=logger, sync_csv=csv_path
        ) as pose:
            if csv_path is not None:
                truth = rig.info.has(p.Capability.GROUND_TRUTH)
                csv = CsvWriter(csv_path, truth=truth, **pose.csv_columns())
                rig.add_listener(csv)
            yield Session([] if csv is None else [csv], pose)
    finally:
        if csv is not None:
            rig.remove_listener(csv)
        stop_recording(rig, recorders)  # removed at once after the CSV: the same samples
        if csv is not None:
            csv.close()


def finish(report: Report, ended: EccbridgeError | None) -> None:
    """Print the summary (or its JSON), then fail with what the device ended the run with."""
    report.emit()
    if ended is not None:
        raise ended
