"""``--save FILE.rrd`` and ``--viewer`` alone, for the commands not yet on :mod:`recordopts`.

``run``, ``goto`` along x, ``simulate``, ``replay`` and ``track`` take the full recording options
(:mod:`eccbridge.cli.recordopts`: ``--connect``, ``--recording-id``, ``--mcap``); ``follow``,
``goto`` in the plane, ``optimize``, ``fit``, ``compare`` and ``tune`` still take these two.

The helpers here keep the commands' edits small and make one promise for all of them: the
recording never changes how a command ends. A recording that cannot be set up for a reason the
user can fix (an unwritable ``--save`` path) is a usage error before anything moves; a viewer
that cannot be reached is one warning line and the run goes on (with ``--save`` if given); a
failure while recording is a warning after the command's own outcome, whose exit code stays.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import click

from eccbridge.cli import recordopts
from eccbridge.cli.recordopts import LiveRecording, OfflineRecording, RecordingRequest

if TYPE_CHECKING:  # rerun is imported only by a command that records
    from eccbridge.recording.rerun_logger import ColumnLogger, RerunLogger
    from eccbridge.rig import Rig

F = TypeVar("F", bound=Callable[..., Any])


def warn(message: str) -> None:
    """One ``eccbridge: warning:`` line on standard error."""
    click.echo(f"eccbridge: warning: {message}", err=True)


def rerun_options(func: F) -> F:
    """``--save FILE.rrd`` (a Rerun recording) and ``--viewer`` (a live Rerun viewer)."""
    func = click.option(
        "--viewer", is_flag=True,
        help="Show the run live in a Rerun viewer (started if none runs; a warning, not an "
        "error, where none can start).",
    )(func)  # fmt: skip
    return click.option(
        "--save", "save_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
        metavar="FILE.rrd", help="Write a Rerun recording of the run to FILE.rrd.",
    )(func)  # fmt: skip


def start_recording(
    rig: Rig, save: Path | None, viewer: bool, meta: Mapping[str, str]
) -> RerunLogger | None:
    """Attach a :class:`~eccbridge.recording.rerun_logger.RerunLogger` to ``rig`` (or None):
    :func:`eccbridge.cli.recordopts.start_recording` with these two options."""
    recording = recordopts.start_recording(rig, RecordingRequest(save, viewer), meta)
    return recording.rerun if recording is not None else None


def stop_recording(rig: Rig, logger: RerunLogger | None) -> None:
    """Detach and close the logger (footer written); problems become warnings, never errors."""
    recordopts.stop_recording(rig, None if logger is None else LiveRecording(rerun=logger))


def open_recording(save: Path | None, viewer: bool, meta: Mapping[str, str]) -> ColumnLogger | None:
    """A stream for a command without a rig, metadata logged, or None: opened before the work
    starts (:func:`eccbridge.cli.recordopts.open_recording` with these two options)."""
    recording = recordopts.open_recording(RecordingRequest(save, viewer), meta)
    return recording.rerun if recording is not None else None


def close_recording(columns: ColumnLogger | None) -> None:
    """Finish and close the stream (the footer); a failure is a warning, never the command's
    error (:func:`eccbridge.cli.recordopts.close_recording`)."""
    recordopts.close_recording(None if columns is None else OfflineRecording(columns, None))
