"""The Rerun listener: a run recorded as a Rerun recording (``.rrd`` file and/or live viewer).

From Python (what the CLI's ``--save``/``--viewer``/``--connect`` do)::

    from eccbridge.recording import rerun_logger as rl

    rec = rl.open_stream(Path("run.rrd"), viewer=False, connect=None, recording_id="run-1")
    with Rig.open("sim://") as rig, rl.RerunLogger(rec, counts_per_rev=1920) as logger:
        logger.log_metadata({"command": "my script"})
        rig.add_listener(logger)
        rig.set_telemetry(500, ground_truth=True)
        ...
        rig.remove_listener(logger)
    # leaving the with-block closed the stream: footer written, `rerun run.rrd` opens it

Why it is built this way:

- **Off the hot path** (:class:`~eccbridge.recording.worker.BatchWorker`): the listener only
  appends the sample to a bounded deque; a worker thread sends what gathered every
  ``interval_s``: 0.5 s to a file, 0.2 s when a viewer watches (its lag).
- **Few calls, one per batch.** A batch of telemetry becomes *one* Arrow record batch holding
  every series (one column per entity, ``rr.send_record_batch``); Rerun splits it into one
  chunk per entity natively (:class:`RowBatch`). Sending each entity with ``send_columns``
  costs a Python-side conversion per entity, strip and timeline, which at 10 batches a second
  and 13 entities was most of the logger's CPU (issue 13, item 7); what is left costs about
  1 ms a batch whatever its length, hence the longer batches for a file.
- **Two timelines.** Everything is on the ``"time"`` duration timeline from ``Sample.t_s``, the
  device's unwrapped clock (a recording lines up with the CSV of the same run row for row), and,
  for a live run, on ``"wall_time"``: the host's clock when the sample arrived, to line a run up
  with anything else recorded on this computer (a camera, another program's log). ``simulate``
  and ``replay`` have no wall clock and log device time only.
- **A valid file on every way out.** :meth:`RerunLogger.close` drains the deque, flushes and
  disconnects: only ``disconnect`` writes the ``.rrd`` footer that ``rerun rrd verify`` checks.
- **Viewer opt-in and fail-fast.** :func:`open_stream` reaches a viewer (``--connect URL``, or
  ``--viewer``: the local one on port 9876, started if none runs) only after a bounded TCP probe
  says something listens: the SDK's own connect blocks 5 s and then buffers without limit when
  nothing does (notes/rerun.md). An unreachable viewer is a warning (``eccbridge.recording``
  logger), never an error; a viewer that goes away mid-run severs its sink only (the file goes
  on) and is a warning at the end.

The same column code (:class:`ColumnLogger`) serves the live listener, ``eccbridge replay`` of
a CSV and ``eccbridge simulate``, so the three produce the same entities and one blueprint.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.parse
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pyarrow as pa  # type: ignore[import-untyped]  # rerun's own dependency; no stubs
import rerun as rr

from eccbridge import protocol as p
from eccbridge.errors import UsageError
from eccbridge.recording import blueprint as bp
from eccbridge.recording import rig_drawing as rd
from eccbridge.recording.columns import WALL, samples_to_columns
from eccbridge.recording.worker import BatchWorker
from eccbridge.rig.samples import Sample

log = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]
Columns = Mapping[str, npt.NDArray[np.generic]]
"""Named columns of equal length: the CSV column names (``t_s``, ``enc0``, ``x_m`` ...)."""

APP_ID = "eccbridge"
TIMELINE = "time"
"""Device time (duration since the first telemetry frame): every recording has it."""
WALL_TIMELINE = "wall_time"
"""The host's clock when a live sample arrived (timestamp): live runs only."""
VIEWER_PORT = 9876
VIEWER_MEMORY_LIMIT = "1GiB"
"""The viewer's own default is 75 % of RAM (notes/rerun.md)."""
PROBE_TIMEOUT_S = 2.0
"""How long the TCP probe of a ``--connect`` viewer may take (a remote one may be slow)."""
DEFAULT_COUNTS_PER_REV = 1920
"""The simulated rig's encoders; used for a CSV, which does not record it."""
FLAG_NAMES = tuple(str(f.name).lower() for f in p.TelemetryFlag)
FLAG_BITS = tuple(int(f) for f in p.TelemetryFlag)
CONTACT_NAME = "contact (0 stick, 1 slip, 2 pivot)"
"""The contact series' name: ``GROUND_TRUTH.contact``'s codes (the 1-D model has only 0 and 1)."""
FILE_INTERVAL_S = 0.5
"""Seconds between two batches sent to a file only: each batch costs a fixed ~1 ms, whatever its
length, so fewer, longer batches are cheaper (at most this much more is lost to a SIGKILL)."""
LIVE_INTERVAL_S = 0.2
"""Seconds between two batches when a viewer watches: the live view's lag."""
TRAIL_PERIOD_S = 0.5
"""Device seconds between two updates of the trail (it is drawn under the case, which moves at
a few cm/s: the lag does not show, and each update resends the whole trail)."""

# Screen y points down in Rerun's 2D views; the drawing's geometry has y up.
_FLIP = np.array([1.0, -1.0])
_COLORS = {
    "case": (200, 200, 200),
    "feet": (255, 200, 40),
    "eccentrics": (90, 170, 255),
    "masses": (255, 80, 80),
    "trail": (80, 220, 120),
}


class ViewerUnavailable(Exception):
    """No live viewer can be reached or started here; the message says why, in one line."""


# --------------------------------------------------------------------------- opening a stream


def _port_open(port: int, timeout_s: float = 0.2, host: str = "127.0.0.1") -> bool:
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False


def _rerun_executable() -> str | None:
    """The ``rerun`` CLI: on PATH, or next to this Python (a venv that is not activated)."""
    found = shutil.which("rerun")
    if found:
        return found
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.exists() else None


def start_viewer(port: int | None = None, timeout_s: float = 8.0) -> str:
    """Reach a running viewer on ``port`` or start one; return its gRPC URL.

    Fails fast (:class:`ViewerUnavailable`) without a display or a ``rerun`` executable, and
    after at most ``timeout_s`` if the started viewer never listens (it is then ended). The
    viewer is started in its own session, so it outlives the command as a viewer should.
    """
    port = VIEWER_PORT if port is None else port
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    if _port_open(port):
        return url
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise ViewerUnavailable("no display (DISPLAY and WAYLAND_DISPLAY unset)")
    exe = _rerun_executable()
    if exe is None:
        raise ViewerUnavailable("the rerun viewer executable was not found")
    try:
        proc = subprocess.Popen(
            [exe, "--port", str(port), "--memory-limit", VIEWER_MEMORY_LIMIT],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
    except OSError as exc:
        raise ViewerUnavailable(f"cannot start {exe}: {exc.strerror or exc}") from None
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise ViewerUnavailable(f"the viewer exited at once (code {proc.returncode})")
        if _port_open(port):
            return url
        time.sleep(0.1)
    # The pip-installed ``rerun`` is a Python wrapper around the binary: end its whole session.
    with contextlib.suppress(OSError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    raise ViewerUnavailable(f"the viewer did not listen on port {port} within {timeout_s:g} s")


def warm_up() -> None:
    """Load now what the first recording would load lazily, while nothing else is running.

    pyarrow imports pandas, where it is installed, on its first array of text (which the
    blueprint's first use makes): hundreds of modules, seconds on a loaded machine. A command
    calls this before it opens the rig, so the import does not hold the interpreter lock
    against the rig's reader thread.
    """
    pa.array(["eccbridge"], type=pa.utf8())


def viewer_url(text: str) -> str:
    """The gRPC URL of ``--connect``: a URL as Rerun takes it, ``HOST:PORT`` or a ``PORT``.

    ``rerun+http://HOST:PORT/proxy`` (or ``rerun+https://``, ``rerun://``) stays as it is; a bare
    port is on this machine, as Rerun's own ``--connect`` reads one.
    """
    text = text.strip()
    if text.isdigit():
        text = f"127.0.0.1:{text}"
    if "://" not in text:
        text = f"rerun+http://{text}/proxy"
    parts = urllib.parse.urlsplit(text)
    if parts.scheme not in ("rerun", "rerun+http", "rerun+https") or parts.path != "/proxy":
        raise UsageError(
            f"--connect {text!r}: expected rerun+http://HOST:PORT/proxy (or rerun+https://, "
            "rerun://), HOST:PORT or PORT"
        )
    try:
        parts.port  # noqa: B018  # parses it: a port out of range raises
    except ValueError as exc:
        raise UsageError(f"--connect {text!r}: {exc}") from None
    if not parts.hostname:
        raise UsageError(f"--connect {text!r}: no host")
    return text


def probe_viewer(url: str, timeout_s: float = PROBE_TIMEOUT_S) -> None:
    """Raise :class:`ViewerUnavailable` unless something listens at ``url``'s host and port.

    The SDK's gRPC sink would block 5 s and then buffer without limit (notes/rerun.md); a TCP
    connect with a bound tells first.
    """
    parts = urllib.parse.urlsplit(url)
    port = parts.port or (80 if parts.scheme == "rerun+http" else 443)
    host = parts.hostname or "127.0.0.1"
    if not _port_open(port, timeout_s, host):
        raise ViewerUnavailable(f"no viewer listens at {host}:{port}")


def open_stream(
    save: Path | None,
    viewer: bool,
    *,
    connect: str | None = None,
    recording_id: str | None = None,
    name: str | None = None,
) -> rr.RecordingStream | None:
    """A recording stream with the asked sinks and the default blueprint, or None if none works.

    ``save``: a file sink. ``connect``: stream to the viewer at that URL (:func:`viewer_url`),
    which must already run. ``viewer`` (without ``connect``): the local viewer, started if none
    runs. ``recording_id``: Rerun's recording id (runs with different ids are separate
    recordings in one viewer, listed side by side; processes that share one write into the
    same recording); default a fresh one. ``name``: the recording's name in the viewer.

    A save path that cannot be written and a malformed ``connect`` are a :class:`UsageError`
    (before the run starts). A viewer that cannot be reached is a warning; ``--save`` still works.
    """
    target = viewer_url(connect) if connect is not None else None
    if save is not None:
        try:
            with save.open("wb"):
                pass
        except OSError as exc:
            raise UsageError(f"cannot write {save}: {exc.strerror or exc}") from None
    url: str | None = None
    if target is not None or viewer:
        flag = "--connect" if target is not None else "--viewer"
        try:
            if target is not None:
                probe_viewer(target)
                url = target
            else:
                url = start_viewer()
        except ViewerUnavailable as exc:
            also = "" if save is None else f", saving {save}"
            log.warning("%s: %s; no live view%s", flag, exc, also)
    if save is None and url is None:
        return None
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id)
    sinks: list[rr.GrpcSink | rr.FileSink] = []
    if url is not None:
        sinks.append(rr.GrpcSink(url))
    if save is not None:
        sinks.append(rr.FileSink(str(save)))
    try:
        rec.set_sinks(*sinks, default_blueprint=bp.default_blueprint())
    except RuntimeError as exc:  # a full or failing --save file: the header is written at once
        raise UsageError(f"cannot write {save}: {exc}") from None
    if name:
        rec.send_recording_name(name)
    return rec


def close_stream(rec: rr.RecordingStream, timeout_s: float = 10.0) -> None:
    """Flush (bounded, for a viewer that went away) and disconnect, which writes the footer.

    A viewer that went away mid-run fails the flush of its sink only: that is logged as a
    warning here (the file, if any, is complete), not raised.
    """
    try:
        rec.flush(timeout_sec=timeout_s)
    except RuntimeError as exc:
        if "grpc" not in str(exc).lower():
            raise
        log.warning("the live view lost part of the run: %s", exc)
    finally:
        rec.disconnect()


# --------------------------------------------------------------------------- columns


def _f64(cols: Columns, *names: str) -> FloatArray:
    return np.column_stack([np.asarray(cols[n], dtype=np.float64) for n in names])


def _ns(t_s: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """Seconds to whole nanoseconds (rounded: the same instant on every entity)."""
    return np.round(np.asarray(t_s, dtype=np.float64) * 1e9).astype(np.int64)


def _field(name: str, kind: str, type_: pa.DataType, **meta: str) -> pa.Field:
    return pa.field(name, type_, metadata={b"rerun:kind": kind.encode()} | {
        f"rerun:{k}".encode(): v.encode() for k, v in meta.items()
    })  # fmt: skip


@functools.lru_cache(maxsize=256)
def _data_field(
    path: str, archetype: str, component: str, kind: str, type_: pa.DataType
) -> pa.Field:
    """The Arrow field of an entity's component column (the same every batch: made once)."""
    return _field(
        f"{path}:{archetype}:{component}", "data", type_, entity_path=path,
        archetype=f"rerun.archetypes.{archetype}", component=f"{archetype}:{component}",
        component_type=f"rerun.components.{kind}",
    )  # fmt: skip


_INDEX_FIELDS = {
    TIMELINE: _field(TIMELINE, "index", pa.duration("ns"), index_name=TIMELINE),
    WALL_TIMELINE: _field(WALL_TIMELINE, "index", pa.timestamp("ns"), index_name=WALL_TIMELINE),
}


# The Arrow types Rerun's archetypes use (what ``LineStrips2D.columns`` etc. would build).
_VEC2 = pa.list_(pa.field("item", pa.float32(), nullable=False), 2)
_STRIP = pa.list_(pa.field("item", _VEC2, nullable=False))


def _offsets(lengths: npt.ArrayLike) -> pa.Array:
    return pa.array(np.concatenate(([0], np.cumsum(lengths))).astype(np.int32))


class RowBatch:
    """Rows of several entities at the same times, as one Arrow record batch sent in one call.

    A column per entity and component (scalars, line strips, points) next to the timelines;
    ``rr.send_record_batch`` splits it into one chunk per entity, the same chunks as
    ``send_columns`` would make (the same Arrow types and Rerun metadata), but the columns are
    built here from flat numpy arrays: the SDK's own conversions go through Python per entity,
    per strip and per point batch, which at 10 batches a second was most of the logger's CPU.
    """

    def __init__(self, t_s: FloatArray, wall_s: FloatArray | None = None) -> None:
        self.rows = int(t_s.size)
        self._fields = [_INDEX_FIELDS[TIMELINE]]
        self._arrays = [pa.array(_ns(t_s).astype("timedelta64[ns]"), pa.duration("ns"))]
        if wall_s is not None:
            self._fields.append(_INDEX_FIELDS[WALL_TIMELINE])
            self._arrays.append(pa.array(_ns(wall_s).astype("datetime64[ns]"), pa.timestamp("ns")))
        self._index = [f.name for f in self._fields]

    def _add(self, entity: str, archetype: str, component: str, kind: str, col: pa.Array) -> None:
        path = entity if entity.startswith("/") else f"/{entity}"
        self._fields.append(_data_field(path, archetype, component, kind, col.type))
        self._arrays.append(col)

    def scalars(self, entity: str, values: FloatArray) -> None:
        """Series ``values`` (rows x k) of ``entity`` (``Scalars``)."""
        flat = np.ascontiguousarray(values, dtype=np.float64).reshape(self.rows, -1)
        k = flat.shape[1]
        offsets = pa.array(np.arange(0, self.rows * k + 1, k, dtype=np.int32))
        col = pa.ListArray.from_arrays(offsets, pa.array(flat.ravel()))
        self._add(entity, "Scalars", "scalars", "Scalar", col)

    def strips(self, entity: str, points: FloatArray, strip_lengths: npt.ArrayLike,
               strips_per_row: npt.ArrayLike) -> None:  # fmt: skip
        """Line strips (``LineStrips2D``): all their points (n x 2) in order, then how many
        points each strip has and how many strips each row has."""
        vec = pa.FixedSizeListArray.from_arrays(
            pa.array(np.ascontiguousarray(points, dtype=np.float32).ravel()), type=_VEC2
        )
        strips = pa.ListArray.from_arrays(_offsets(strip_lengths), vec, type=_STRIP)
        col = pa.ListArray.from_arrays(_offsets(strips_per_row), strips)
        self._add(entity, "LineStrips2D", "strips", "LineStrip2D", col)

    def points(self, entity: str, points: FloatArray, points_per_row: npt.ArrayLike) -> None:
        """Points (``Points2D`` positions): all of them (n x 2), and how many each row has."""
        vec = pa.FixedSizeListArray.from_arrays(
            pa.array(np.ascontiguousarray(points, dtype=np.float32).ravel()), type=_VEC2
        )
        col = pa.ListArray.from_arrays(_offsets(points_per_row), vec)
        self._add(entity, "Points2D", "positions", "Position2D", col)

    def send(self, rec: rr.RecordingStream) -> None:
        """One call for every column added."""
        if len(self._arrays) > len(self._index):
            batch = pa.RecordBatch.from_arrays(self._arrays, schema=pa.schema(self._fields))
            rr.send_record_batch(batch, recording=rec, index=self._index)


class ColumnLogger:
    """Sends columns of a run or of a model trajectory to a stream, and draws the rig.

    Stateful across batches: the series styles are sent once, the displacement is measured from
    the first known position, the drawing keeps its frame clock (``fps``) and its trail. Not
    thread-safe: one thread (the worker, or replay's) owns it.
    """

    def __init__(
        self,
        rec: rr.RecordingStream,
        *,
        counts_per_rev: int = DEFAULT_COUNTS_PER_REV,
        fps: float = 30.0,
    ) -> None:
        self.rec = rec
        self.counts_per_rev = counts_per_rev
        self.fps = fps
        self.samples = 0
        self.frames = 0
        self._styled: set[str] = set()
        self._origin: tuple[float, float, float] | None = None
        self._last_frame_s = -math.inf
        self._last_trail_s = -math.inf
        self._trail_pending = False
        self._last_drawn: tuple[float, float | None] | None = None
        self._trail = rd.Trail()
        self._drawing_styled = False
        self._batch: RowBatch | None = None

    # ---------------------------------------------------------------- plumbing

    def _series(self, entity: str, values: FloatArray, names: Sequence[str]) -> None:
        """Add a series to the batch being built (its names and style once, static)."""
        if entity not in self._styled:
            self.rec.log(entity, rr.SeriesLines(names=list(names)), static=True)
            self._styled.add(entity)
        assert self._batch is not None
        self._batch.scalars(entity, values)

    def log_metadata(self, meta: Mapping[str, str]) -> None:
        """The recording's facts, once: a text document for people, a property for programs."""
        lines = ["| | |", "|---|---|", *(f"| {k} | {v} |" for k, v in meta.items())]
        doc = rr.TextDocument("\n".join(lines), media_type=rr.MediaType.MARKDOWN)
        self.rec.log(bp.META, doc, static=True)
        if meta:
            # AnyValues' stub types **kwargs as its drop_untyped_nones flag; values are strings.
            values = rr.AnyValues(**{k: str(v) for k, v in meta.items()})  # type: ignore[arg-type]
            self.rec.send_property("eccbridge", values)

    # ---------------------------------------------------------------- a run (telemetry)

    def log_run(self, cols: Columns) -> None:
        """A batch of telemetry in the CSV's column names (sorted by time).

        ``wall_s`` (host arrival times, Unix seconds), when present, adds the wall timeline.
        """
        t = np.asarray(cols["t_s"], dtype=np.float64)
        if t.size == 0:
            return
        self.samples += t.size
        wall = np.asarray(cols[WALL], dtype=np.float64) if WALL in cols else None
        self._batch = RowBatch(t, wall)
        self._series(f"{bp.SPEED}/w0", _f64(cols, "w0_rad_s", "sp0_rad_s"), ("w0", "sp0"))
        self._series(f"{bp.SPEED}/w1", _f64(cols, "w1_rad_s", "sp1_rad_s"), ("w1", "sp1"))
        enc = _f64(cols, "enc0", "enc1")
        angle = rd.wheel_angle_from_counts(enc, self.counts_per_rev)
        self._series(bp.ANGLE, angle, ("phi0 (encoder)", "phi1 (encoder)"))
        self._series(bp.ENCODER, enc, ("enc0", "enc1"))
        self._series(bp.DUTY, _f64(cols, "duty0", "duty1"), ("duty0", "duty1"))
        flags = np.asarray(cols["flags"], dtype=np.int64)
        bits = np.column_stack([(flags & b) != 0 for b in FLAG_BITS]).astype(np.float64)
        self._series(bp.FLAGS, bits, FLAG_NAMES)
        self._series(bp.MODE, _f64(cols, "mode0", "mode1"), ("mode0", "mode1"))
        pose: FloatArray | None = None
        if "x_m" in cols:
            pose = _f64(cols, "x_m", "y_m", "theta_rad")
            rel = pose - self._origin_of(pose)
            self._series(bp.DISPLACEMENT, rel[:, :2], ("x", "y"))
            self._series(bp.HEADING, rel[:, 2:], ("theta",))
        phis: FloatArray | None = None
        if "phi0_rad" in cols:
            phis = _f64(cols, "phi0_rad", "phi1_rad")
            self._series(bp.TRUE_ANGLE, phis, ("phi0 (truth)", "phi1 (truth)"))
            force = _f64(cols, "normal_n", "friction_x_n", "friction_y_n")
            self._series(bp.FORCE, force, ("normal", "friction x", "friction y"))
            self._series(bp.CONTACT, _f64(cols, "contact"), (CONTACT_NAME,))
        self._batch.send(self.rec)
        self._batch = None
        if phis is None:
            phis = angle
        if pose is None:
            pose = np.zeros((t.size, 3))
        self._draw(t, pose, phis[:, 0], phis[:, 1], wall)

    # ---------------------------------------------------------------- a model trajectory

    def log_model(self, cols: Columns) -> None:
        """A batch of the line model's trajectory (``eccbridge simulate``'s CSV columns)."""
        t = np.asarray(cols["t_s"], dtype=np.float64)
        if t.size == 0:
            return
        self.samples += t.size
        x = np.asarray(cols["x_m"], dtype=np.float64)
        pose = np.column_stack((x, np.zeros_like(x), np.zeros_like(x)))
        self._batch = RowBatch(t)
        self._series(bp.DISPLACEMENT, (pose - self._origin_of(pose))[:, :1], ("x",))
        self._series(bp.VELOCITY, _f64(cols, "v_m_s"), ("v",))
        self._series(bp.TRUE_ANGLE, _f64(cols, "phi_rad"), ("phi0 (model)",))
        self._series(bp.TRUE_SPEED, _f64(cols, "omega_rad_s"), ("w0 (model)",))
        self._series(bp.FORCE, _f64(cols, "N_n", "F_n"), ("normal", "friction x"))
        self._series(bp.TORQUE, _f64(cols, "M_n_m"), ("motor torque",))
        mode = np.asarray(cols["mode"])
        slip = (mode == "slip") if mode.dtype.kind in "US" else mode.astype(np.float64) != 0
        self._series(bp.CONTACT, slip.astype(np.float64)[:, None], (CONTACT_NAME,))
        self._batch.send(self.rec)
        self._batch = None
        phi = np.asarray(cols["phi_rad"], dtype=np.float64)
        self._draw(t, pose, phi, None, None)

    # ---------------------------------------------------------------- the drawing

    def _origin_of(self, pose: FloatArray) -> FloatArray:
        """The first known pose of the run (displacements are from there); NaN until one is."""
        if self._origin is None:
            ok = np.flatnonzero(np.isfinite(pose).all(axis=1))
            if ok.size:
                x, y, th = pose[ok[0]]
                self._origin = (float(x), float(y), float(th))
        return np.array(self._origin if self._origin is not None else (math.nan,) * 3)

    def _style_drawing(self, wheels: int) -> None:
        """Colours and sizes once, static and per instance (the shapes' count never changes)."""
        if self._drawing_styled:
            return
        self._drawing_styled = True
        c = _COLORS
        self.rec.log(
            f"{bp.RIG}/body",
            rr.LineStrips2D.from_fields(
                colors=[c["case"]] + [c["eccentrics"]] * (2 * wheels),
                radii=[0.001] + [0.0008] * (2 * wheels),
            ),
            rr.Points2D.from_fields(
                colors=[c["feet"]] * 4 + [c["masses"]] * wheels,
                radii=[0.004] * 4 + [0.005] * wheels,
            ),
            static=True,
        )
        self.rec.log(
            f"{bp.RIG}/trail",
            rr.LineStrips2D.from_fields(colors=c["trail"], radii=0.0007),
            static=True,
        )

    def _draw(
        self,
        t: FloatArray,
        pose: FloatArray,
        phi0: FloatArray,
        phi1: FloatArray | None,
        wall: FloatArray | None,
    ) -> None:
        """Frames at about ``fps`` on device time, sent as columns.

        One entity, ``rig/body``, holds a frame's lines (case outline, then the dials, then the
        rods) and points (the four feet, then the point masses), so a batch of frames costs one
        ``send_columns``, not one per shape. The trail is resent (whole) when it grew, at most
        every :data:`TRAIL_PERIOD_S` of device time, and once more by :meth:`finish`.
        """
        idx = rd.frame_times(t, self._last_frame_s, self.fps)
        if not idx:
            return
        self._last_frame_s = float(t[idx[-1]])
        kept: list[int] = []
        shapes: list[FloatArray] = []
        dots: list[FloatArray] = []
        strip_lengths: list[int] = []
        strips_per_row: list[int] = []
        dots_per_row: list[int] = []
        trail_at: list[int] = []
        trails: list[FloatArray] = []
        for i in idx:
            x, y, th = (float(v) for v in pose[i])
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
                continue  # a sample whose ground truth was lost: no frame
            frame = rd.draw(
                rd.Pose2D(x, y, th),
                (float(phi0[i]), None if phi1 is None else float(phi1[i])),
            )
            self._style_drawing(len(frame.rods))
            kept.append(i)
            parts = [frame.case, *frame.dials, *frame.rods]
            shapes.extend(parts)
            strip_lengths.extend(len(a) for a in parts)
            strips_per_row.append(len(parts))
            dots.append(np.concatenate((frame.feet, frame.masses)))
            dots_per_row.append(len(dots[-1]))
            self._trail_pending |= self._trail.add(x, y)
            if self._trail_pending and t[i] - self._last_trail_s >= TRAIL_PERIOD_S:
                trail_at.append(i)
                trails.append(self._trail.array())
                self._last_trail_s, self._trail_pending = float(t[i]), False
        if not kept:
            return
        self._last_drawn = (float(t[kept[-1]]), None if wall is None else float(wall[kept[-1]]))
        self.frames += len(kept)
        body = RowBatch(t[kept], None if wall is None else wall[kept])
        body.strips(f"{bp.RIG}/body", np.concatenate(shapes) * _FLIP, strip_lengths,
                    strips_per_row)  # fmt: skip
        body.points(f"{bp.RIG}/body", np.concatenate(dots) * _FLIP, dots_per_row)
        body.send(self.rec)
        if trails:
            self._send_trail(t[trail_at], None if wall is None else wall[trail_at], trails)

    def _send_trail(
        self, t: FloatArray, wall: FloatArray | None, trails: Sequence[FloatArray]
    ) -> None:
        rows = RowBatch(t, wall)
        rows.strips(f"{bp.RIG}/trail", np.concatenate(trails) * _FLIP,
                    [len(a) for a in trails], [1] * len(trails))  # fmt: skip
        rows.send(self.rec)

    def finish(self) -> None:
        """The trail's last growth, if it was held back (call before the stream closes)."""
        if self._trail_pending and self._last_drawn is not None:
            t, wall = self._last_drawn
            self._send_trail(
                np.array([t]), None if wall is None else np.array([wall]), [self._trail.array()]
            )
            self._trail_pending = False


# --------------------------------------------------------------------------- the listener


class RerunLogger(BatchWorker):
    """A rig listener that records telemetry to a Rerun stream from a worker thread.

    ``logger(sample)`` (on the rig's reader thread) only hands the sample over
    (:class:`~eccbridge.recording.worker.BatchWorker`); the worker sends what has gathered every
    ``interval_s`` seconds (:data:`FILE_INTERVAL_S`; :data:`LIVE_INTERVAL_S` for a live view).
    :meth:`close` must be called (the CLI does, in ``finally``; a ``with`` block does too); it
    is idempotent and never raises for the sink's sake: a failure of the recording is kept in
    :attr:`error` and reported by the caller as a warning, so it can never hide the command's
    own error or change its exit code.
    """

    def __init__(
        self,
        rec: rr.RecordingStream,
        *,
        counts_per_rev: int = DEFAULT_COUNTS_PER_REV,
        interval_s: float = FILE_INTERVAL_S,
        fps: float = 30.0,
        max_pending: int = 200_000,
        close_timeout_s: float = 10.0,
    ) -> None:
        self.rec = rec
        self.columns = ColumnLogger(rec, counts_per_rev=counts_per_rev, fps=fps)
        super().__init__(
            name="eccbridge-rerun",
            interval_s=interval_s,
            max_pending=max_pending,
            close_timeout_s=close_timeout_s,
        )

    def log_metadata(self, meta: Mapping[str, str]) -> None:
        """Log the recording's metadata (call before the run; from the command's thread)."""
        self.columns.log_metadata(meta)

    def handle(self, samples: list[Sample], wall_s: list[float]) -> None:
        self.columns.log_run(samples_to_columns(samples, wall_s))

    def finish(self) -> None:
        try:
            if self.error is None:
                self.columns.finish()
        finally:
            close_stream(self.rec, self.close_timeout_s)
