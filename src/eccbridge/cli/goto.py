"""``eccbridge goto``: drive the body to a target displacement with the host loop, and stop.

The host's control loop (:mod:`eccbridge.control.loop`) runs the goto controller
(:mod:`eccbridge.control.goto`) on the rig with the device in the loop; the command adds what a
rig command has (one line per failure, wheels stopped on every way out, CSV, progress on standard
error, a summary on standard output).
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from eccbridge import protocol as p
from eccbridge.cli.common import OneLineCommand, one_line_errors
from eccbridge.cli.poseopts import open_pose, pose_options
from eccbridge.cli.rerunopts import rerun_options, start_recording, stop_recording
from eccbridge.cli.rigopts import PORT_HELP, baud_option, connect_options, open_rig, port_option
from eccbridge.control import GotoResult, GotoSettings, LoopStats, Tick, goto, require_pose_source
from eccbridge.control.goto import GotoController
from eccbridge.errors import UsageError
from eccbridge.recording import CsvWriter

PROGRESS_EVERY_S = 0.5
"""Seconds of rig time between two progress lines."""


def summary_lines(
    result: GotoResult, csv: CsvWriter | None, pose: str = "ground truth"
) -> list[str]:
    """The summary, one fact per line."""
    loop = result.loop
    out = [
        f"target: {result.target_m:+.4f} m",
        f"reached: {result.reached_m:+.4f} m (from x = {result.start_x_m:+.4f} m, {pose})",
        f"error: {result.error_m * 1e3:+.1f} mm",
        f"time: {result.time_s:.2f} s, {result.approaches} approach(es)"
        + (", sense of rotation flipped after the first motion" if result.sign_flipped else ""),
        f"revolutions: w0 {result.revolutions:+.2f}",
        f"ticks: {loop.ticks} at {1.0 / loop.period_s:g} Hz, {loop.missed} missed, "
        f"{loop.commands_sent} commands sent",
        f"jitter: mean {loop.jitter_mean_s * 1e3:.2f} ms, rms {loop.jitter_rms_s * 1e3:.2f} ms, "
        f"max {loop.jitter_max_s * 1e3:.2f} ms",
    ]
    if csv is not None:
        out.append(f"csv: {csv.path} ({csv.rows} rows)")
    return out


@click.command(
    cls=OneLineCommand,
    help="Drive the body to a target displacement TARGET (m, along its axis, from where it is) "
    f"and stop within a tolerance; needs a position source (the simulated rig's ground truth). "
    f"PORT: {PORT_HELP}",
)
@port_option
@click.option("--target", "target_m", type=float, required=True,
              help="Target displacement in metres (negative: towards -x).")  # fmt: skip
@click.option("--tolerance", "tolerance_m", type=float, default=0.005, show_default=True,
              help="Stop within this many metres of the target (> 0).")  # fmt: skip
@click.option("--timeout", "timeout_s", type=float, default=60.0, show_default=True,
              help="Give up after this many seconds (exit code 7).")  # fmt: skip
@click.option("--rate", "rate_hz", type=float, default=50.0, show_default=True,
              help="Control loop rate in Hz (telemetry: max(100, rate)).")  # fmt: skip
@click.option("--max-drive", "drive_max", type=float, default=1.0, show_default=True,
              help="Duty far from the target.")  # fmt: skip
@click.option("--min-drive", "drive_min", type=float, default=0.9, show_default=True,
              help="Duty near the target (the model's case stops below ~0.87).")  # fmt: skip
@click.option("--csv", "csv_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write every telemetry row to this CSV file.")  # fmt: skip
@click.option("--no-progress", is_flag=True, help="No progress lines on standard error.")
@pose_options
@rerun_options
@baud_option
@connect_options
@one_line_errors
def command(
    port: str | None,
    target_m: float,
    tolerance_m: float,
    timeout_s: float,
    rate_hz: float,
    drive_max: float,
    drive_min: float,
    csv_path: Path | None,
    no_progress: bool,
    pose_text: str,
    calib_path: Path | None,
    pose_lost_s: float,
    save_path: Path | None,
    viewer: bool,
    baud: int,
    connect_timeout_s: float,
    reset_wait_s: float | None,
) -> None:
    """Check the inputs, open the rig, run goto, stop, summarise."""
    if not abs(target_m) < float("inf"):
        raise UsageError(f"--target must be a finite number, got {target_m}")
    if not 1 <= rate_hz <= 1000:  # slower, a tick would outlast the timeout and the settling
        raise UsageError(f"--rate must be in [1, 1000] Hz, got {rate_hz:g}")
    settings = GotoSettings(
        tolerance_m=tolerance_m, timeout_s=timeout_s, drive_max=drive_max, drive_min=drive_min
    )
    GotoController(target_m, settings)  # validates before the port is opened
    csv: CsvWriter | None = None
    with open_rig(port, baud, connect_timeout_s, reset_wait_s) as rig:
        if pose_text == "truth":
            require_pose_source(rig)
        assert rig.info is not None
        if csv_path is not None:
            csv = CsvWriter(csv_path, truth=rig.info.has(p.Capability.GROUND_TRUTH))
            rig.add_listener(csv)
        shown = [-PROGRESS_EVERY_S]
        start: list[float] = []

        def progress(tick: Tick, stats: LoopStats) -> None:
            if tick.pose is not None and not start:
                start.append(tick.pose.x_m)
            if no_progress or tick.t_s - shown[0] < PROGRESS_EVERY_S:
                return
            shown[0] = tick.t_s
            where = "no pose yet"
            if tick.pose is not None:
                where = f"{tick.pose.x_m - start[0]:+.4f} m"
            click.echo(
                f"goto {target_m:+.4f} m: t {tick.t_s:6.2f} s, at {where}, "
                f"{stats.ticks} ticks, {stats.missed} missed",
                file=sys.stderr,
            )

        recording = None
        try:
            meta = {"command": "goto", "profile": f"goto {target_m:+.4f} m",
                    "parameters": f"tolerance {tolerance_m} m, timeout {timeout_s} s, "
                    f"rate {rate_hz} Hz, drive {drive_min}..{drive_max}"}  # fmt: skip
            recording = start_recording(rig, save_path, viewer, meta)
            with open_pose(
                rig, pose_text, calib_path, pose_lost_s, recording=recording, sync_csv=csv_path
            ) as pose:
                result = goto(
                    rig,
                    target_m,
                    settings,
                    rate_hz=rate_hz,
                    telemetry_hz=max(100, int(rate_hz)),
                    pose_source=pose.source,
                    on_tick=progress,
                )
        finally:
            if csv is not None:
                rig.remove_listener(csv)
            stop_recording(rig, recording)  # removed at once after the CSV: the same samples
            if csv is not None:
                csv.close()
    for line in summary_lines(result, csv, pose.label) + pose.summary_lines():
        click.echo(line)
