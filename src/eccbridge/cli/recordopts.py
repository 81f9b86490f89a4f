"""The recording options of ``run``, ``goto``, ``simulate`` and ``replay`` (and commands to come).

``@recording_options`` adds them all and hands the command one ``recording: RecordingRequest``:

- ``--save FILE.rrd``: a Rerun recording;
- ``--viewer``: a live view in the local Rerun viewer (started if none runs);
- ``--connect URL``: a live view in a viewer that already runs, here or elsewhere
  (``rerun+http://HOST:9876/proxy``, ``HOST:PORT`` or ``PORT``), instead of starting one;
- ``--recording-id ID``: Rerun's recording id (runs with different ids sit side by side in one
  viewer; by default each run is its own recording);
- ``--mcap FILE.mcap``: the same signals as MCAP (Foxglove, ROS 2 bag tools; the ``mcap`` extra).

A rig command attaches and detaches them with :func:`start_recording` / :func:`stop_recording`
(in a ``finally``), a command without a rig uses :func:`open_recording` / :func:`close_recording`.
They make one promise for all commands: the recording never changes how a command ends. A
recording that cannot be set up for a reason the user can fix (an unwritable path, a missing
extra, a malformed URL) is a usage error before anything moves; a viewer that cannot be reached
is one warning line and the run goes on (with the files if asked); a failure while recording is
a warning after the command's own outcome, whose exit code stays. Files are finished (Rerun's
footer, MCAP's summary) on every way out: normal end, Ctrl-C, a lost port.
"""

from __future__ import annotations

import contextlib
import functools
import logging
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import click

if TYPE_CHECKING:  # rerun and mcap are imported only by a command that records
    from eccbridge.recording.columns import Columns
    from eccbridge.recording.mcap_writer import McapFile, McapLogger
    from eccbridge.recording.rerun_logger import ColumnLogger, RerunLogger
    from eccbridge.rig import DeviceInfo, Rig

F = TypeVar("F", bound=Callable[..., Any])

log = logging.getLogger("eccbridge.cli")


@dataclass(frozen=True)
class RecordingRequest:
    """What the command line asked to record."""

    save: Path | None = None
    viewer: bool = False
    connect: str | None = None
    recording_id: str | None = None
    mcap: Path | None = None

    @property
    def rerun(self) -> bool:
        """Whether a Rerun stream is wanted (a file or a live view)."""
        return self.save is not None or self.viewer or self.connect is not None

    @property
    def any(self) -> bool:
        """Whether anything is to be recorded."""
        return self.rerun or self.mcap is not None

    def prepare(self) -> None:
        """Load what the recording needs and check what can be checked, before the rig opens.

        Importing rerun (and, through pyarrow, pandas where it is installed) takes a second or
        more, several on a loaded machine; done while a rig is open it holds the interpreter
        lock against the rig's reader thread, whose late heartbeats then trip the device's host
        watchdog (and in lockstep, device time stands still meanwhile). A malformed
        ``--connect`` URL and a missing ``mcap`` extra are usage errors here, before anything
        moves.
        """
        if self.rerun:
            from eccbridge.recording import rerun_logger as rl

            if self.connect is not None:
                rl.viewer_url(self.connect)
            rl.warm_up()
        if self.mcap is not None:
            from eccbridge.recording import mcap_writer

            mcap_writer.require_extra()

    def outputs(self) -> list[str]:
        """Where the recording goes, for a summary line."""
        out = [str(p) for p in (self.save, self.mcap) if p is not None]
        if self.connect is not None:
            out.append(f"the viewer at {self.connect}")
        elif self.viewer:
            out.append("the viewer")
        return out


def recording_options(func: F) -> F:
    """The recording options (module docstring), handed over as ``recording``."""

    @functools.wraps(func)
    def wrapper(
        *args: Any,
        save_path: Path | None,
        viewer: bool,
        connect_url: str | None,
        recording_id: str | None,
        mcap_path: Path | None,
        **kwargs: Any,
    ) -> Any:
        request = RecordingRequest(save_path, viewer, connect_url, recording_id, mcap_path)
        request.prepare()
        return func(*args, recording=request, **kwargs)

    path = click.Path(dir_okay=False, path_type=Path)
    options = [
        click.option("--save", "save_path", type=path, default=None, metavar="FILE.rrd",
                     help="Write a Rerun recording of the run to FILE.rrd."),
        click.option("--viewer", is_flag=True,
                     help="Show the run live in the local Rerun viewer (started if none runs; a "
                     "warning, not an error, where none can start)."),
        click.option("--connect", "connect_url", default=None, metavar="URL",
                     help="Stream live to a Rerun viewer that already runs, here or elsewhere: "
                     "rerun+http://HOST:9876/proxy, HOST:PORT or PORT (a warning if none "
                     "listens)."),
        click.option("--recording-id", "recording_id", default=None, metavar="ID",
                     help="Rerun recording id (runs with different ids sit side by side in one "
                     "viewer; default: a new one per run)."),
        click.option("--mcap", "mcap_path", type=path, default=None, metavar="FILE.mcap",
                     help="Also write the signals as MCAP (Foxglove, ROS 2 bag tools; needs the "
                     "mcap extra)."),
    ]  # fmt: skip
    for option in reversed(options):
        wrapper = option(wrapper)
    return wrapper  # type: ignore[return-value]


def _name(meta: Mapping[str, str]) -> str:
    return " ".join(v for v in (meta.get("command"), meta.get("profile")) if v)


@dataclass
class LiveRecording:
    """The listeners attached to a rig for one command."""

    rerun: RerunLogger | None = None
    mcap: McapLogger | None = None

    @property
    def listeners(self) -> list[RerunLogger | McapLogger]:
        """The recorders there are, each a rig listener."""
        return [w for w in (self.mcap, self.rerun) if w is not None]


def start_recording(
    rig: Rig, request: RecordingRequest, meta: Mapping[str, str]
) -> LiveRecording | None:
    """Attach the asked recorders to ``rig`` (None when nothing is asked or reachable).

    rerun and mcap are imported only when asked for, so commands without these options start
    as fast as before. Call :func:`stop_recording` in a ``finally``.
    """
    if not request.any:
        return None
    out = LiveRecording()
    info = rig.info
    facts = {**device_metadata(info), **meta}
    try:
        if request.mcap is not None:
            from eccbridge.recording.mcap_writer import McapLogger

            out.mcap = McapLogger(request.mcap, facts)
        if request.rerun:
            from eccbridge.recording import rerun_logger as rl

            rec = rl.open_stream(
                request.save, request.viewer, connect=request.connect,
                recording_id=request.recording_id, name=_name(meta),
            )  # fmt: skip
            if rec is not None:
                cpr = info.counts_per_rev if info is not None else rl.DEFAULT_COUNTS_PER_REV
                live = request.viewer or request.connect is not None
                interval = rl.LIVE_INTERVAL_S if live else rl.FILE_INTERVAL_S
                out.rerun = rl.RerunLogger(rec, counts_per_rev=cpr, interval_s=interval)
                out.rerun.log_metadata(facts)
    except BaseException:
        _close_all(out)
        raise
    for listener in out.listeners:
        rig.add_listener(listener)
    return out if out.listeners else None


def device_metadata(info: DeviceInfo | None) -> dict[str, str]:
    """Metadata of a rig's handshake: firmware, protocol and schema, board, limits, port."""
    out: dict[str, str] = {}
    if info is not None:
        for line in info.lines():
            key, _, value = line.partition(": ")
            out[key] = value
    return out


def _close_all(recording: LiveRecording) -> None:
    for worker in recording.listeners:
        what = "MCAP file" if worker is recording.mcap else "Rerun recording"
        try:
            worker.close()
        except Exception as exc:  # the command's own outcome must stand
            log.warning("the %s may be incomplete: %s", what, exc)
            continue
        if worker.error is not None:
            log.warning("the %s may be incomplete: %s", what, worker.error)
        if worker.dropped:
            log.warning(
                "the %s dropped %d samples (the recorder fell behind)", what, worker.dropped
            )


def stop_recording(rig: Rig, recording: LiveRecording | None) -> None:
    """Detach and close the recorders (files finished); problems become warnings, never errors."""
    if recording is None:
        return
    for listener in recording.listeners:
        with contextlib.suppress(Exception):
            rig.remove_listener(listener)
    _close_all(recording)


class OfflineRecording:
    """Recorders for a command without a rig (``simulate``, ``replay``): the same sinks."""

    def __init__(self, rerun: ColumnLogger | None, mcap: McapFile | None) -> None:
        self.rerun = rerun
        self.mcap = mcap

    def log_run(self, cols: Columns) -> None:
        """A batch of a run's telemetry (a CSV of ``run``/``goto``)."""
        if self.rerun is not None:
            self.rerun.log_run(cols)
        if self.mcap is not None:
            self.mcap.write_run(cols)

    def log_model(self, cols: Columns) -> None:
        """A batch of the line model's trajectory."""
        if self.rerun is not None:
            self.rerun.log_model(cols)
        if self.mcap is not None:
            self.mcap.write_model(cols)

    def log_camera(self, cols: Columns) -> None:
        """A batch of tracked frames to MCAP (``track``; its Rerun view is the camera's own,
        :class:`~eccbridge.vision.rerun_view.CameraLogger` on :attr:`rerun`'s stream)."""
        if self.mcap is not None:
            self.mcap.write_camera(cols)


def open_recording(
    request: RecordingRequest, meta: Mapping[str, str], *, counts_per_rev: int | None = None
) -> OfflineRecording | None:
    """The recorders of a command without a rig, metadata logged, or None.

    ``counts_per_rev``: of the rig whose telemetry is replayed (the drawing's dials from the
    encoder counts); default the simulated rig's.

    Opened before the work starts, so an unwritable path is refused at once and a run that
    fails half-way still leaves valid (shorter) files after :func:`close_recording`.
    """
    if not request.any:
        return None
    mcap: McapFile | None = None
    columns: ColumnLogger | None = None
    if request.mcap is not None:
        from eccbridge.recording.mcap_writer import McapFile

        mcap = McapFile(request.mcap, meta)
    if request.rerun:
        from eccbridge.recording import rerun_logger as rl

        try:
            rec = rl.open_stream(
                request.save, request.viewer, connect=request.connect,
                recording_id=request.recording_id, name=_name(meta),
            )  # fmt: skip
        except BaseException:
            if mcap is not None:
                mcap.finish()
            raise
        if rec is not None:
            cpr = counts_per_rev if counts_per_rev is not None else rl.DEFAULT_COUNTS_PER_REV
            columns = rl.ColumnLogger(rec, counts_per_rev=cpr)
            columns.log_metadata(meta)
    if columns is None and mcap is None:
        return None
    return OfflineRecording(columns, mcap)


def close_recording(recording: OfflineRecording | None) -> None:
    """Finish the files (footer, summary); a failure is a warning, never the command's error."""
    if recording is None:
        return
    for what, close in _closers(recording):
        try:
            close()
        except Exception as exc:
            log.warning("the %s may be incomplete: %s", what, exc)


def _closers(recording: OfflineRecording) -> Iterator[tuple[str, Callable[[], None]]]:
    if recording.mcap is not None:
        yield "MCAP file", recording.mcap.finish
    if recording.rerun is not None:
        from eccbridge.recording import rerun_logger as rl

        columns = recording.rerun

        def close_rerun() -> None:
            try:
                columns.finish()
            finally:
                rl.close_stream(columns.rec)

        yield "Rerun recording", close_rerun
