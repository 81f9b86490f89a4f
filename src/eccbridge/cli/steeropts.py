"""Options and helpers shared by the steering commands (``goto --x/--y``, ``follow``).

The motion table the controllers plan with (:mod:`eccbridge.control.motion`) is either a TOML
file (``--motion-table``) or built from the planar model for the port's parameters (a
``sim://`` URL's ``mu=...``, then ``--model-param NAME=VALUE``), cached per parameter set. The
CSV and the Rerun recording are attached around the run as ``run`` and the 1-D ``goto`` do.
"""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import click

from eccbridge import protocol as p
from eccbridge.cli.rerunopts import start_recording, stop_recording
from eccbridge.cli.values import FiniteFloat
from eccbridge.control.loop import LoopStats, Tick
from eccbridge.control.motion import MotionTable, load_motion_table
from eccbridge.control.planar import PlanarSettings
from eccbridge.errors import UsageError
from eccbridge.recording import CsvWriter
from eccbridge.rig import Rig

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
    if not 0 < rate_hz <= 1000:
        raise click.BadParameter(f"--rate must be in (0, 1000] Hz, got {rate_hz:g}")
    return rate_hz


def run_options(func: F) -> F:
    """``--rate``, ``--csv`` and ``--no-progress`` of the rig's control-loop commands."""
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


def pose_text(tick: Tick) -> str:
    """The pose of a tick for progress lines."""
    pose = tick.pose
    assert pose is not None
    return f"at ({pose.x_m:+.4f} m, {pose.y_m:+.4f} m, {math.degrees(pose.theta_rad):+.1f} deg)"


@contextlib.contextmanager
def recorded(
    rig: Rig,
    csv_path: Path | None,
    save_path: Path | None,
    viewer: bool,
    meta: dict[str, str],
) -> Iterator[list[CsvWriter]]:
    """The CSV and the Rerun recording attached for the run; yields ``[csv]`` (or ``[]``)."""
    assert rig.info is not None
    csv: CsvWriter | None = None
    if csv_path is not None:
        csv = CsvWriter(csv_path, truth=rig.info.has(p.Capability.GROUND_TRUTH))
        rig.add_listener(csv)
    recording = None
    try:
        recording = start_recording(rig, save_path, viewer, meta)
        yield [] if csv is None else [csv]
    finally:
        if csv is not None:
            rig.remove_listener(csv)
        stop_recording(rig, recording)  # removed at once after the CSV: the same samples
        if csv is not None:
            csv.close()
