"""The Rerun listener: a run recorded as a Rerun recording (``.rrd`` file and/or live viewer).

Why it is built this way:

- **Off the hot path.** The rig calls listeners on its reader thread, which also feeds the
  device's watchdog; a slow listener delays reading. :meth:`RerunLogger.__call__` therefore only
  appends the sample to a bounded deque (an atomic operation under the GIL, no lock). A worker
  thread drains it every ``interval_s`` (0.1 s: 10 Hz) and sends each quantity as *columns*
  (``send_columns``), which costs a small fraction of logging sample by sample (notes:
  ~44 us a ``log`` call against ~0.4 us a sample in columns). If the worker falls behind, the
  deque's bound (``max_pending``) drops samples, counted in :attr:`RerunLogger.dropped`, rather
  than growing without limit or blocking the reader.
- **Device time.** Everything goes on the ``"time"`` duration timeline from ``Sample.t_s``, the
  device's unwrapped clock, so a recording lines up with the CSV of the same run row for row.
- **A valid file on every way out.** :meth:`close` drains the deque, flushes and disconnects:
  only ``disconnect`` writes the ``.rrd`` footer that ``rerun rrd verify`` checks. The CLI calls
  it in ``finally`` blocks (normal end, Ctrl-C, lost port). The worker is a daemon thread and
  ``close`` joins it with a bound, so a wedged sink can never keep the process alive.
- **Viewer opt-in and fail-fast.** A live viewer is started (or an already running one reached)
  by :func:`open_stream` with a bounded wait; without a display or a ``rerun`` executable it
  raises :class:`ViewerUnavailable` at once, never the SDK's multi-second blocking connect or
  its unbounded buffering (notes/rerun.md).

The same column code (:class:`ColumnLogger`) serves the live listener, ``eccbridge replay`` of
a CSV and ``eccbridge simulate``, so the three produce the same entities and one blueprint.
"""

from __future__ import annotations

import collections
import contextlib
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt
import rerun as rr

from eccbridge import protocol as p
from eccbridge.errors import UsageError
from eccbridge.recording import blueprint as bp
from eccbridge.recording import rig_drawing as rd
from eccbridge.rig.samples import DeviceInfo, Sample

FloatArray = npt.NDArray[np.float64]
Columns = Mapping[str, npt.NDArray[np.generic]]
"""Named columns of equal length: the CSV column names (``t_s``, ``enc0``, ``x_m`` ...)."""

APP_ID = "eccbridge"
TIMELINE = "time"
VIEWER_PORT = 9876
VIEWER_MEMORY_LIMIT = "1GiB"
"""The viewer's own default is 75 % of RAM (notes/rerun.md)."""
DEFAULT_COUNTS_PER_REV = 1920
"""The simulated rig's encoders; used for a CSV, which does not record it."""
FLAG_NAMES = tuple(str(f.name).lower() for f in p.TelemetryFlag)
FLAG_BITS = tuple(int(f) for f in p.TelemetryFlag)

TRUTH_EXTRA = ("phi0_rad", "phi1_rad", "normal_n", "friction_x_n", "friction_y_n", "contact")
"""Ground-truth fields a live sample carries beyond the CSV's ``x_m, y_m, theta_rad``."""
CONTACT_NAME = "contact (0 stick, 1 slip, 2 pivot)"
"""The contact series' name: ``GROUND_TRUTH.contact``'s codes (the 1-D model has only 0 and 1)."""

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


def _port_open(port: int, timeout_s: float = 0.2) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=timeout_s):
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


def open_stream(
    save: Path | None,
    viewer: bool,
    *,
    warn: Callable[[str], None],
    recording_id: str | None = None,
    viewer_url: str | None = None,
) -> rr.RecordingStream | None:
    """A recording stream with the asked sinks and the default blueprint, or None if none works.

    A save path that cannot be written is a :class:`UsageError` (before the run starts). A
    viewer that cannot be reached is a warning through ``warn``; ``--save`` still works.
    """
    if save is not None:
        try:
            with save.open("wb"):
                pass
        except OSError as exc:
            raise UsageError(f"cannot write {save}: {exc.strerror or exc}") from None
    url: str | None = None
    if viewer:
        try:
            url = viewer_url or start_viewer()
        except ViewerUnavailable as exc:
            warn(f"--viewer: {exc}; no live view" + ("" if save is None else f", saving {save}"))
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
    return rec


def close_stream(rec: rr.RecordingStream, timeout_s: float = 10.0) -> None:
    """Flush (bounded, for a viewer that went away) and disconnect, which writes the footer."""
    try:
        rec.flush(timeout_sec=timeout_s)
    finally:
        rec.disconnect()


# --------------------------------------------------------------------------- columns


def samples_to_columns(samples: Sequence[Sample]) -> dict[str, npt.NDArray[np.generic]]:
    """The samples as CSV-named columns, plus the live-only truth fields when present.

    One pass over the samples with plain tuples, then one array per column: the cheap way to
    turn a thousand records a second into columns.
    """
    tel = [s.telemetry for s in samples]
    cols: dict[str, npt.NDArray[np.generic]] = {
        "t_s": np.fromiter((s.t_s for s in samples), np.float64, len(samples)),
        "seq": np.fromiter((s.seq for s in samples), np.int64, len(samples)),
    }
    ints = np.array(
        [(t.enc0, t.enc1, t.flags, t.mode0, t.mode1) for t in tel], dtype=np.int64
    ).reshape(-1, 5)
    floats = np.array(
        [(t.w0_rad_s, t.w1_rad_s, t.sp0_rad_s, t.sp1_rad_s, t.duty0_q15, t.duty1_q15) for t in tel],
        dtype=np.float64,
    ).reshape(-1, 6)
    for i, name in enumerate(("enc0", "enc1", "flags", "mode0", "mode1")):
        cols[name] = ints[:, i]
    for i, name in enumerate(("w0_rad_s", "w1_rad_s", "sp0_rad_s", "sp1_rad_s")):
        cols[name] = floats[:, i]
    cols["duty0"] = floats[:, 4] / 32767.0
    cols["duty1"] = floats[:, 5] / 32767.0
    if any(s.truth is not None for s in samples):
        nan = (math.nan,) * 9
        truth = np.array(
            [
                nan
                if s.truth is None
                else (
                    s.truth.x_m,
                    s.truth.y_m,
                    s.truth.theta_rad,
                    s.truth.phi0_rad,
                    s.truth.phi1_rad,
                    s.truth.normal_n,
                    s.truth.friction_x_n,
                    s.truth.friction_y_n,
                    s.truth.contact,
                )
                for s in samples
            ],
            dtype=np.float64,
        ).reshape(-1, 9)
        for i, name in enumerate(("x_m", "y_m", "theta_rad", *TRUTH_EXTRA)):
            cols[name] = truth[:, i]
    return cols


def _f64(cols: Columns, *names: str) -> FloatArray:
    return np.column_stack([np.asarray(cols[n], dtype=np.float64) for n in names])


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
        self._trail = rd.Trail()
        self._drawing_styled = False

    # ---------------------------------------------------------------- plumbing

    def _series(
        self, entity: str, t_s: FloatArray, values: FloatArray, names: Sequence[str]
    ) -> None:
        if entity not in self._styled:
            self.rec.log(entity, rr.SeriesLines(names=list(names)), static=True)
            self._styled.add(entity)
        self.rec.send_columns(
            entity,
            indexes=[rr.TimeColumn(TIMELINE, duration=t_s)],
            columns=rr.Scalars.columns(scalars=values),
        )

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
        """A batch of telemetry in the CSV's column names (sorted by time)."""
        t = np.asarray(cols["t_s"], dtype=np.float64)
        if t.size == 0:
            return
        self.samples += t.size
        self._series(f"{bp.SPEED}/w0", t, _f64(cols, "w0_rad_s", "sp0_rad_s"), ("w0", "sp0"))
        self._series(f"{bp.SPEED}/w1", t, _f64(cols, "w1_rad_s", "sp1_rad_s"), ("w1", "sp1"))
        enc = _f64(cols, "enc0", "enc1")
        angle = rd.wheel_angle_from_counts(enc, self.counts_per_rev)
        self._series(bp.ANGLE, t, angle, ("phi0 (encoder)", "phi1 (encoder)"))
        self._series(bp.ENCODER, t, enc, ("enc0", "enc1"))
        self._series(bp.DUTY, t, _f64(cols, "duty0", "duty1"), ("duty0", "duty1"))
        flags = np.asarray(cols["flags"], dtype=np.int64)
        bits = np.column_stack([(flags & b) != 0 for b in FLAG_BITS]).astype(np.float64)
        self._series(bp.FLAGS, t, bits, FLAG_NAMES)
        self._series(bp.MODE, t, _f64(cols, "mode0", "mode1"), ("mode0", "mode1"))
        pose: FloatArray | None = None
        if "x_m" in cols:
            pose = _f64(cols, "x_m", "y_m", "theta_rad")
            rel = pose - self._origin_of(pose)
            self._series(bp.DISPLACEMENT, t, rel[:, :2], ("x", "y"))
            self._series(bp.HEADING, t, rel[:, 2:], ("theta",))
        phis: FloatArray | None = None
        if "phi0_rad" in cols:
            phis = _f64(cols, "phi0_rad", "phi1_rad")
            self._series(bp.TRUE_ANGLE, t, phis, ("phi0 (truth)", "phi1 (truth)"))
            force = _f64(cols, "normal_n", "friction_x_n", "friction_y_n")
            self._series(bp.FORCE, t, force, ("normal", "friction x", "friction y"))
            self._series(bp.CONTACT, t, _f64(cols, "contact"), (CONTACT_NAME,))
        if phis is None:
            phis = angle
        if pose is None:
            pose = np.zeros((t.size, 3))
        self._draw(t, pose, phis[:, 0], phis[:, 1])

    # ---------------------------------------------------------------- a model trajectory

    def log_model(self, cols: Columns) -> None:
        """A batch of the line model's trajectory (``eccbridge simulate``'s CSV columns)."""
        t = np.asarray(cols["t_s"], dtype=np.float64)
        if t.size == 0:
            return
        self.samples += t.size
        x = np.asarray(cols["x_m"], dtype=np.float64)
        pose = np.column_stack((x, np.zeros_like(x), np.zeros_like(x)))
        self._series(bp.DISPLACEMENT, t, (pose - self._origin_of(pose))[:, :1], ("x",))
        self._series(bp.VELOCITY, t, _f64(cols, "v_m_s"), ("v",))
        self._series(bp.TRUE_ANGLE, t, _f64(cols, "phi_rad"), ("phi0 (model)",))
        self._series(bp.TRUE_SPEED, t, _f64(cols, "omega_rad_s"), ("w0 (model)",))
        self._series(bp.FORCE, t, _f64(cols, "N_n", "F_n"), ("normal", "friction x"))
        self._series(bp.TORQUE, t, _f64(cols, "M_n_m"), ("motor torque",))
        mode = np.asarray(cols["mode"])
        slip = (mode == "slip") if mode.dtype.kind in "US" else mode.astype(np.float64) != 0
        self._series(bp.CONTACT, t, slip.astype(np.float64)[:, None], (CONTACT_NAME,))
        phi = np.asarray(cols["phi_rad"], dtype=np.float64)
        self._draw(t, pose, phi, None)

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
        self, t: FloatArray, pose: FloatArray, phi0: FloatArray, phi1: FloatArray | None
    ) -> None:
        """Frames at about ``fps`` on device time, sent as columns.

        One entity, ``rig/body``, holds a frame's lines (case outline, then the dials, then the
        rods) and points (the four feet, then the point masses), so a batch of frames costs one
        ``send_columns`` (plus one for the trail when it grew), not one per shape.
        """
        idx = rd.frame_times(t, self._last_frame_s, self.fps)
        if not idx:
            return
        self._last_frame_s = float(t[idx[-1]])
        times: list[float] = []
        strips: list[FloatArray] = []
        points: list[FloatArray] = []
        n_strips: list[int] = []
        n_points: list[int] = []
        trail_t: list[float] = []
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
            times.append(float(t[i]))
            shapes = [frame.case, *frame.dials, *frame.rods]
            strips.extend(a * _FLIP for a in shapes)
            n_strips.append(len(shapes))
            points.append(np.concatenate((frame.feet, frame.masses)) * _FLIP)
            n_points.append(len(points[-1]))
            if self._trail.add(x, y):
                trail_t.append(float(t[i]))
                trails.append(self._trail.array() * _FLIP)
        if not times:
            return
        self.frames += len(times)
        self.rec.send_columns(
            f"{bp.RIG}/body",
            indexes=[rr.TimeColumn(TIMELINE, duration=np.array(times))],
            columns=[
                *rr.LineStrips2D.columns(strips=strips).partition(n_strips),
                *rr.Points2D.columns(positions=np.concatenate(points)).partition(n_points),
            ],
        )
        if trails:
            self.rec.send_columns(
                f"{bp.RIG}/trail",
                indexes=[rr.TimeColumn(TIMELINE, duration=np.array(trail_t))],
                columns=rr.LineStrips2D.columns(strips=trails),
            )


# --------------------------------------------------------------------------- the listener


class RerunLogger:
    """A rig listener that records telemetry to a Rerun stream from a worker thread.

    ``logger(sample)`` (on the rig's reader thread) only appends to a bounded deque; the worker
    sends what has gathered every ``interval_s`` seconds. :meth:`close` must be called (the CLI
    does, in ``finally``); it is idempotent and never raises for the sink's sake: a failure of
    the recording is kept in :attr:`error` and reported by the caller as a warning, so it can
    never hide the command's own error or change its exit code.
    """

    def __init__(
        self,
        rec: rr.RecordingStream,
        *,
        counts_per_rev: int = DEFAULT_COUNTS_PER_REV,
        interval_s: float = 0.1,
        fps: float = 30.0,
        max_pending: int = 200_000,
        close_timeout_s: float = 10.0,
    ) -> None:
        if not 0.0 < interval_s <= 1.0:
            raise UsageError(f"interval_s must be in (0, 1] s, got {interval_s}")
        self.rec = rec
        self.columns = ColumnLogger(rec, counts_per_rev=counts_per_rev, fps=fps)
        self.interval_s = interval_s
        self.max_pending = max_pending
        self.close_timeout_s = close_timeout_s
        self.dropped = 0
        self.error: BaseException | None = None
        self.batches = 0
        self._pending: collections.deque[Sample] = collections.deque()
        self._stop = threading.Event()
        self._closed = False
        self._close_lock = threading.Lock()
        self._worker = threading.Thread(target=self._run, name="eccbridge-rerun", daemon=True)
        self._worker.start()

    def __call__(self, sample: Sample) -> None:
        """On the reader thread: hand the sample over, nothing else (drop it if far behind)."""
        if len(self._pending) >= self.max_pending or self._closed:
            self.dropped += 1
            return
        self._pending.append(sample)

    def log_metadata(self, meta: Mapping[str, str]) -> None:
        """Log the recording's metadata (call before the run; from the command's thread)."""
        self.columns.log_metadata(meta)

    def _drain(self) -> None:
        n = len(self._pending)
        if n == 0 or self.error is not None:
            return
        batch = [self._pending.popleft() for _ in range(n)]
        try:
            self.columns.log_run(samples_to_columns(batch))
            self.batches += 1
        except Exception as exc:  # the recording fails, never the run
            self.error = exc

    def _run(self) -> None:
        while not self._stop.wait(self.interval_s):
            self._drain()

    def close(self) -> None:
        """Send what is left, flush, disconnect (the footer); idempotent, bounded in time."""
        with self._close_lock:
            if self._closed:
                return
            self._closed = True
        self._stop.set()
        self._worker.join(self.close_timeout_s)
        if self._worker.is_alive():
            self.error = self.error or TimeoutError("the recording worker did not stop")
        else:
            self._drain()
        try:
            close_stream(self.rec, self.close_timeout_s)
        except Exception as exc:
            self.error = self.error or exc

    def __enter__(self) -> RerunLogger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def device_metadata(info: DeviceInfo | None) -> dict[str, str]:
    """Metadata of a rig's handshake: firmware, protocol and schema, board, limits, port."""
    out: dict[str, str] = {}
    if info is not None:
        for line in info.lines():
            key, _, value = line.partition(": ")
            out[key] = value
    return out
