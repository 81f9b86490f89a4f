"""``eccbridge goto``: drive the body to a target and stop there, with the host loop.

Two forms: ``--target M`` drives along the case's axis to a displacement from where it is
(:mod:`eccbridge.control.goto`, the longitudinal wheel only); ``--x X --y Y [--heading DEG]``
drives to a pose in the pose source's frame with both wheels (:mod:`eccbridge.control.planar`).
The command adds what a rig command has (one line per failure, wheels stopped on every way out,
CSV, progress on standard error, a summary on standard output).
"""

from __future__ import annotations

import math
from pathlib import Path

import click

from eccbridge.cli.common import OneLineCommand, one_line_errors
from eccbridge.cli.output import Report, json_option
from eccbridge.cli.recordopts import RecordingRequest, recording_options
from eccbridge.cli.rigopts import PORT_HELP, baud_option, connect_options, open_rig, port_option
from eccbridge.cli.steeropts import (
    Session,
    finish,
    motion_table,
    planar_settings,
    pose_at,
    progress_printer,
    run_options,
    session,
    steering_options,
)
from eccbridge.cli.values import FiniteFloat
from eccbridge.control import GotoResult, GotoSettings, Tick, goto
from eccbridge.control.goto import GotoController
from eccbridge.control.loop import Pose
from eccbridge.control.planar import PoseResult, check_target, goto_pose
from eccbridge.errors import UsageError
from eccbridge.rig.discovery import resolve_port

LINE_TOLERANCE_M = 0.005
PLANAR_TOLERANCE_M = 0.01


def summary(result: GotoResult, run: Session) -> Report:
    """The summary of a goto along x: one fact per line, or one JSON document (``--json``)."""
    r = result
    flipped = ", sense of rotation flipped after the first motion" if r.sign_flipped else ""
    out = Report("goto")
    out.add("target_m", r.target_m, f"target: {r.target_m:+.4f} m")
    out.add("reached_m", r.reached_m,
            f"reached: {r.reached_m:+.4f} m (from x = {r.start_x_m:+.4f} m, "
            f"{run.pose.label})")  # fmt: skip
    out.add("start_x_m", r.start_x_m)
    out.add("error_m", r.error_m, f"error: {r.error_m * 1e3:+.1f} mm")
    out.add("time_s", r.time_s, f"time: {r.time_s:.2f} s, {r.approaches} approach(es){flipped}")
    out.add("approaches", r.approaches)
    out.add("sign_flipped", r.sign_flipped)
    out.add("revolutions", {"w0": r.revolutions}, f"revolutions: w0 {r.revolutions:+.2f}")
    run.add_tail(out, r.loop, r.ended)
    return out


def _pose(pose: Pose) -> dict[str, float]:
    return {"x_m": pose.x_m, "y_m": pose.y_m, "theta_rad": pose.theta_rad}


def pose_summary(result: PoseResult, run: Session) -> Report:
    """The summary of a goto in the plane: one fact per line, or one JSON document."""
    r = result
    head = (
        "" if r.target_heading_rad is None else f", {math.degrees(r.target_heading_rad):+.1f} deg"
    )
    out = Report("goto")
    out.add("target", {"x_m": r.target_x_m, "y_m": r.target_y_m,
                       "theta_rad": r.target_heading_rad},
            f"target: ({r.target_x_m:+.4f} m, {r.target_y_m:+.4f} m{head})")  # fmt: skip
    out.add("start", _pose(r.start), f"start: ({r.start.x_m:+.4f} m, {r.start.y_m:+.4f} m, "
            f"{math.degrees(r.start.theta_rad):+.1f} deg)")  # fmt: skip
    out.add("reached", _pose(r.end), f"reached: ({r.end.x_m:+.4f} m, {r.end.y_m:+.4f} m, "
            f"{math.degrees(r.end.theta_rad):+.1f} deg, {run.pose.label})")  # fmt: skip
    out.add("error_m", r.distance_m, f"error: {r.distance_m * 1e3:.1f} mm, heading "
            f"{math.degrees(r.heading_error_rad):+.1f} deg")  # fmt: skip
    out.add("heading_error_rad", r.heading_error_rad)
    out.add("time_s", r.time_s, f"time: {r.time_s:.2f} s, {r.steps} step(s)")
    out.add("steps", r.steps)
    run.add_tail(out, r.loop, r.ended)
    return out


@click.command(
    cls=OneLineCommand,
    help="Drive the body to a target and stop there: --target M along its axis (from where it "
    "is), or --x X --y Y [--heading DEG] in the plane (the pose source's frame). Needs a "
    "position source (--pose: the simulated rig's ground truth, a camera, UDP). "
    f"PORT: {PORT_HELP}",
)
@port_option
@click.option(
    "--target",
    "target_m",
    type=FiniteFloat(),
    default=None,
    help="Target displacement along the case's axis in metres (negative: towards -x).",
)
@click.option("--x", "x_m", type=FiniteFloat(), default=None, help="Target x in metres (with --y).")
@click.option("--y", "y_m", type=FiniteFloat(), default=None, help="Target y in metres (with --x).")
@click.option(
    "--heading",
    "heading_deg",
    type=FiniteFloat(),
    default=None,
    help="Target heading in degrees from +x (with --x/--y; default: any).",
)
@click.option(
    "--tolerance",
    "tolerance_m",
    type=FiniteFloat(),
    default=None,
    help=f"Stop within this many metres of the target (> 0; default "
    f"{LINE_TOLERANCE_M} along x, {PLANAR_TOLERANCE_M} in the plane).",
)
@click.option(
    "--timeout",
    "timeout_s",
    type=FiniteFloat(),
    default=None,
    help="Give up after this many seconds (exit code 7; default 60 along x, 120 in the plane).",
)
@click.option(
    "--max-drive",
    "drive_max",
    type=FiniteFloat(),
    default=1.0,
    show_default=True,
    help="Duty far from the target (--target).",
)
@click.option(
    "--min-drive",
    "drive_min",
    type=FiniteFloat(),
    default=0.9,
    show_default=True,
    help="Duty near the target (--target; the model's case stops below ~0.87).",
)
@steering_options
@run_options
@recording_options
@json_option
@baud_option
@connect_options
@one_line_errors
def command(
    port: str | None,
    target_m: float | None,
    x_m: float | None,
    y_m: float | None,
    heading_deg: float | None,
    tolerance_m: float | None,
    timeout_s: float | None,
    rate_hz: float,
    drive_max: float,
    drive_min: float,
    heading_tolerance_deg: float,
    latency_s: float,
    table_path: Path | None,
    model_params: tuple[str, ...],
    csv_path: Path | None,
    no_progress: bool,
    pose_text: str,
    calib_path: Path | None,
    pose_lost_s: float,
    recording: RecordingRequest,
    baud: int,
    connect_timeout_s: float,
    reset_wait_s: float | None,
) -> None:
    """Check the inputs, open the rig, run goto, stop, summarise."""
    pose_args = (pose_text, calib_path, pose_lost_s)
    planar = x_m is not None or y_m is not None or heading_deg is not None
    if planar == (target_m is not None):
        raise UsageError("give either --target (along the axis) or --x and --y (in the plane)")
    if planar:
        if x_m is None or y_m is None:
            raise UsageError("--x and --y go together (and --heading with them)")
        settings = planar_settings(
            tolerance_m=PLANAR_TOLERANCE_M if tolerance_m is None else tolerance_m,
            heading_tolerance_deg=heading_tolerance_deg,
            timeout_s=120.0 if timeout_s is None else timeout_s,
            latency_s=latency_s,
        )
        heading = None if heading_deg is None else math.radians(heading_deg)
        check_target(x_m, y_m, heading)  # before the table is built and the port opened
        port = resolve_port(port)  # the table is the port's model: know which port first
        table = motion_table(port, table_path, model_params)
        what = f"goto ({x_m:+.4f}, {y_m:+.4f})"
        with open_rig(port, baud, connect_timeout_s, reset_wait_s) as rig:
            meta = {"command": "goto", "profile": what + ("" if heading_deg is None else
                    f" heading {heading_deg:g} deg"), "parameters": f"tolerance "
                    f"{settings.tolerance_m} m, {heading_tolerance_deg} deg, timeout "
                    f"{settings.timeout_s} s, rate {rate_hz} Hz, table {table.source}"}  # fmt: skip
            with session(rig, csv_path, recording, meta, pose_args) as run:
                result = goto_pose(
                    rig, x_m, y_m, heading, table, settings,
                    rate_hz=rate_hz, telemetry_hz=max(100, int(rate_hz)),
                    pose_source=run.pose.source, keep_ended=True,
                    on_tick=progress_printer(what, no_progress, pose_at),
                )  # fmt: skip
        finish(pose_summary(result, run), result.ended)
        return
    assert target_m is not None
    tol = LINE_TOLERANCE_M if tolerance_m is None else tolerance_m
    line_settings = GotoSettings(
        tolerance_m=tol, timeout_s=60.0 if timeout_s is None else timeout_s,
        drive_max=drive_max, drive_min=drive_min,
    )  # fmt: skip
    GotoController(target_m, line_settings)  # validates before the port is opened
    with open_rig(port, baud, connect_timeout_s, reset_wait_s) as rig:
        start: list[float] = []

        def where(tick: Tick) -> str:
            assert tick.pose is not None
            if not start:
                start.append(tick.pose.x_m)
            return f"at {tick.pose.x_m - start[0]:+.4f} m"

        meta = {"command": "goto", "profile": f"goto {target_m:+.4f} m",
                "parameters": f"tolerance {tol} m, timeout {line_settings.timeout_s} s, "
                f"rate {rate_hz} Hz, drive {drive_min}..{drive_max}"}  # fmt: skip
        with session(rig, csv_path, recording, meta, pose_args) as run:
            result1 = goto(
                rig, target_m, line_settings, rate_hz=rate_hz,
                telemetry_hz=max(100, int(rate_hz)), pose_source=run.pose.source,
                keep_ended=True,
                on_tick=progress_printer(f"goto {target_m:+.4f} m", no_progress, where),
            )  # fmt: skip
    finish(summary(result1, run), result1.ended)
