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

from eccbridge.cli.recordopts import device_metadata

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
    """Attach a :class:`~eccbridge.recording.rerun_logger.RerunLogger` to ``rig`` (or None).

    Returns None when neither ``--save`` nor a reachable viewer asks for a recording; rerun is
    only imported when one does, so commands without these options start as fast as before.
    """
    if save is None and not viewer:
        return None
    from eccbridge.recording import rerun_logger as rl

    rec = rl.open_stream(save, viewer)
    if rec is None:
        return None
    info = rig.info
    cpr = info.counts_per_rev if info is not None else rl.DEFAULT_COUNTS_PER_REV
    logger = rl.RerunLogger(rec, counts_per_rev=cpr)
    logger.log_metadata({**device_metadata(info), **meta})
    rig.add_listener(logger)
    return logger


def stop_recording(rig: Rig, logger: RerunLogger | None) -> None:
    """Detach and close the logger (footer written); problems become warnings, never errors."""
    if logger is None:
        return
    try:
        rig.remove_listener(logger)
        logger.close()
    except Exception as exc:  # the command's own outcome must stand
        warn(f"the Rerun recording may be incomplete: {exc}")
        return
    if logger.error is not None:
        warn(f"the Rerun recording may be incomplete: {logger.error}")
    if logger.dropped:
        warn(f"the Rerun recording dropped {logger.dropped} samples (the logger fell behind)")


def open_recording(save: Path | None, viewer: bool, meta: Mapping[str, str]) -> ColumnLogger | None:
    """A stream for a command without a rig (``simulate``, ``replay``), metadata logged, or None.

    Opened before the work starts, so an unwritable ``--save`` path is refused at once and a
    run that fails half-way still leaves a valid (shorter) recording after
    :func:`close_recording`.
    """
    if save is None and not viewer:
        return None
    from eccbridge.recording import rerun_logger as rl

    rec = rl.open_stream(save, viewer)
    if rec is None:
        return None
    columns = rl.ColumnLogger(rec)
    columns.log_metadata(meta)
    return columns


def close_recording(columns: ColumnLogger | None) -> None:
    """Flush and disconnect (the footer); a failure is a warning, never the command's error."""
    if columns is None:
        return
    from eccbridge.recording import rerun_logger as rl

    try:
        rl.close_stream(columns.rec)
    except Exception as exc:
        warn(f"the Rerun recording may be incomplete: {exc}")
