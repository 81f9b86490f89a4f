"""``eccbridge follow PATH``: drive the body along waypoints (CSV or TOML) and stop at the end.

The path follower of :mod:`eccbridge.control.follow` runs in the host loop with the device in the
loop; the command adds what a rig command has (one line per failure, wheels stopped on every way
out, CSV, progress on standard error, a summary with the cross-track error on standard output).
"""

from __future__ import annotations

import math
from pathlib import Path

import click

from eccbridge.cli.common import OneLineCommand, one_line_errors
from eccbridge.cli.goto import PLANAR_TOLERANCE_M
from eccbridge.cli.output import Report, json_option
from eccbridge.cli.recordopts import RecordingRequest, recording_options
from eccbridge.cli.rigopts import PORT_HELP, baud_option, connect_options, open_rig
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
from eccbridge.control.follow import CROSS_TRACK_SPACING_M, FollowResult, follow
from eccbridge.control.path import load_path


def summary(result: FollowResult, run: Session) -> Report:
    """The summary: one fact per line, or one JSON document (``--json``)."""
    r = result
    end_x, end_y = r.path.points[-1]
    head = ""
    if r.path.final_heading_rad is not None:
        head = f", {math.degrees(r.path.final_heading_rad):+.1f} deg"
    out = Report("follow")
    out.add("path", {"name": r.path.name, "waypoints": len(r.path.points),
                     "length_m": r.path.length_m},
            f"path: {r.path.name}, {len(r.path.points)} waypoints, "
            f"{r.path.length_m:.3f} m")  # fmt: skip
    out.add("end", {"x_m": end_x, "y_m": end_y, "theta_rad": r.path.final_heading_rad},
            f"end: ({end_x:+.4f} m, {end_y:+.4f} m{head})")  # fmt: skip
    out.add("reached", {"x_m": r.end.x_m, "y_m": r.end.y_m, "theta_rad": r.end.theta_rad},
            f"reached: ({r.end.x_m:+.4f} m, {r.end.y_m:+.4f} m, "
            f"{math.degrees(r.end.theta_rad):+.1f} deg, {run.pose.label}), error "
            f"{r.end_distance_m * 1e3:.1f} mm, heading "
            f"{math.degrees(r.end_heading_error_rad):+.1f} deg")  # fmt: skip
    out.add("error_m", r.end_distance_m)
    out.add("heading_error_rad", r.end_heading_error_rad)
    out.add("cross_track_m", {"rms": r.cross_track_rms_m, "max": r.cross_track_max_m},
            f"cross-track: rms {r.cross_track_rms_m * 1e3:.1f} mm, max "
            f"{r.cross_track_max_m * 1e3:.1f} mm (every {CROSS_TRACK_SPACING_M * 1e3:g} mm of "
            "travel)")  # fmt: skip
    out.add("time_s", r.time_s, f"time: {r.time_s:.2f} s, {r.steps} step(s)")
    out.add("steps", r.steps)
    run.add_tail(out, r.loop, r.ended)
    return out


@click.command(
    cls=OneLineCommand,
    help="Drive the body along the waypoints of PATH (CSV with x_m,y_m[,heading_deg] columns, or "
    "TOML [[waypoint]] tables; a heading only on the last) and stop at its end. Needs a position "
    f"source (--pose: the simulated rig's ground truth, a camera, UDP). PORT: {PORT_HELP}",
)
@click.argument("path_file", metavar="PATH", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--port", required=True, help="The rig: device path or URL.")
@click.option(
    "--tolerance",
    "tolerance_m",
    type=FiniteFloat(),
    default=PLANAR_TOLERANCE_M,
    show_default=True,
    help="Stop within this many metres of the last waypoint.",
)
@click.option(
    "--timeout",
    "timeout_s",
    type=FiniteFloat(),
    default=300.0,
    show_default=True,
    help="Give up after this many seconds (exit code 7).",
)
@click.option(
    "--lookahead",
    "lookahead_m",
    type=FiniteFloat(),
    default=0.03,
    show_default=True,
    help="Steer for the point this many metres ahead along the path.",
)
@steering_options
@run_options
@recording_options
@json_option
@baud_option
@connect_options
@one_line_errors
def command(
    path_file: Path,
    port: str,
    tolerance_m: float,
    timeout_s: float,
    lookahead_m: float,
    rate_hz: float,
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
    """Read the path, open the rig, follow, stop, summarise."""
    path = load_path(path_file)
    settings = planar_settings(
        tolerance_m=tolerance_m,
        heading_tolerance_deg=heading_tolerance_deg,
        timeout_s=timeout_s,
        latency_s=latency_s,
        lookahead_m=lookahead_m,
    )
    table = motion_table(port, table_path, model_params)
    what = f"follow {path_file.name}"
    with open_rig(port, baud, connect_timeout_s, reset_wait_s) as rig:
        meta = {"command": "follow", "profile": f"{what} ({path.length_m:.3f} m)",
                "parameters": f"tolerance {tolerance_m} m, lookahead {lookahead_m} m, "
                f"timeout {timeout_s} s, rate {rate_hz} Hz, table {table.source}"}  # fmt: skip
        pose_args = (pose_text, calib_path, pose_lost_s)
        with session(rig, csv_path, recording, meta, pose_args) as run:
            result = follow(
                rig, path, table, settings, rate_hz=rate_hz,
                telemetry_hz=max(100, int(rate_hz)), pose_source=run.pose.source,
                keep_ended=True, on_tick=progress_printer(what, no_progress, pose_at),
            )  # fmt: skip
    finish(summary(result, run), result.ended)
