"""Tracking a whole video: every frame's observation, the clock fit, the track's CSV.

:func:`track_frames` runs the :class:`~eccbridge.vision.tracker.Tracker` over a frame source and
keeps every frame's :class:`~eccbridge.vision.tracker.Observation`, also when the video breaks
(what came before the break is kept; :attr:`TrackResult.broken` says where it broke).
:func:`write_track_csv` writes one row per frame (a frame without the case is a row marked
``lost``, a repeated frame one marked ``duplicate``; nothing is interpolated), with device time
when a clock fit is given. :func:`write_merged_csv` interleaves the run's telemetry rows and the
camera's rows on device time, each kind with its own columns (empty in the other's rows).
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from eccbridge.errors import UsageError
from eccbridge.vision.frames import FrameSource, VideoFile
from eccbridge.vision.sync import ClockFit
from eccbridge.vision.tracker import Observation, Tracker

FloatArray = npt.NDArray[np.float64]
TRACK_COLUMNS = (
    "frame",
    "t_video_s",
    "t_s",
    "x_m",
    "y_m",
    "theta_rad",
    "phi0_rad",
    "phi1_rad",
    "reproj_px",
    "ids",
    "status",
    "led",
)
CAMERA_COLUMNS = (
    "cam_x_m",
    "cam_y_m",
    "cam_theta_rad",
    "cam_phi0_rad",
    "cam_phi1_rad",
    "cam_status",
)


@dataclass
class TrackResult:
    """A tracked video: its observations, and why it ended early (None if it did not)."""

    observations: list[Observation] = field(default_factory=list)
    size: tuple[int, int] = (0, 0)
    fps: float = math.nan
    broken: str | None = None
    cpu_s: float = 0.0

    @property
    def found(self) -> int:
        """Frames in which the case was found."""
        return sum(o.found for o in self.observations)

    def array(self, name: str) -> FloatArray:
        """One field over all frames (``t_s``, ``x_m``, ``led``...)."""
        return np.array([getattr(o, name) for o in self.observations], dtype=np.float64)


def track_frames(
    source: FrameSource,
    tracker: Tracker,
    *,
    on_frame: Callable[[Observation, npt.NDArray[np.uint8]], None] | None = None,
) -> TrackResult:
    """Track every frame of ``source`` (``on_frame`` sees each observation and its picture)."""
    result = TrackResult(size=source.size, fps=source.fps)
    cpu = time.process_time()
    try:
        while True:
            frame = source.read()
            if frame is None:
                break
            obs = tracker.track(frame.image, frame.index, frame.t_s)
            result.observations.append(obs)
            if on_frame is not None:
                on_frame(obs, frame.image)
    finally:
        result.cpu_s = time.process_time() - cpu
        if isinstance(source, VideoFile):
            result.broken = source.broken
    return result


def _f(x: float, digits: int = 7) -> str:
    return f"{x:.{digits}g}" if math.isfinite(x) else "nan"


def status(obs: Observation) -> str:
    """``ok``, ``lost`` or ``duplicate``."""
    return "duplicate" if obs.duplicate else ("ok" if obs.found else "lost")


def write_track_csv(path: Path, result: TrackResult, clock: ClockFit | None = None) -> int:
    """One row per frame (see the module notes); ``t_s`` is device time with a clock fit, else
    empty. Returns the rows written."""
    try:
        fh = path.open("w", newline="", encoding="ascii")
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror or exc}") from None
    with fh:
        w = csv.writer(fh)
        w.writerow(TRACK_COLUMNS)
        for o in result.observations:
            t_dev = "" if clock is None else f"{float(clock.to_device(o.t_s)):.6f}"
            w.writerow(
                (
                    o.index,
                    f"{o.t_s:.6f}",
                    t_dev,
                    _f(o.x_m),
                    _f(o.y_m),
                    _f(o.theta_rad),
                    _f(o.phi0_rad),
                    _f(o.phi1_rad),
                    _f(o.residual_px, 3),
                    " ".join(map(str, o.ids)),
                    status(o),
                    _f(o.led, 4),
                )
            )
    return len(result.observations)


def read_csv_columns(path: Path, what: str) -> tuple[list[str], dict[str, list[str]]]:
    """A CSV's header and its columns as text (a file that cannot be read is a usage error)."""
    try:
        with path.open(newline="", encoding="ascii") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise UsageError(f"cannot read {what} {path}: {exc}") from None
    if not rows:
        raise UsageError(f"{what} {path} is empty")
    header = rows[0]
    cols: dict[str, list[str]] = {h: [] for h in header}
    for n, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        if len(row) != len(header):
            raise UsageError(f"{path}:{n}: {len(row)} fields, the header has {len(header)}")
        for h, v in zip(header, row, strict=True):
            cols[h].append(v)
    return header, cols


def numeric(cols: Mapping[str, list[str]], name: str, path: Path) -> FloatArray:
    """Column ``name`` as numbers (an empty field is NaN)."""
    if name not in cols:
        raise UsageError(f"{path} has no column {name!r}")
    try:
        return np.array([float(v) if v != "" else math.nan for v in cols[name]], np.float64)
    except ValueError as exc:
        raise UsageError(f"{path}: column {name}: {exc}") from None


def write_merged_csv(
    path: Path,
    run_header: list[str],
    run_cols: Mapping[str, list[str]],
    result: TrackResult,
    clock: ClockFit,
) -> int:
    """The run's rows and the camera's rows, sorted by device time (``t_s``): the run's columns
    filled in its rows, ``cam_*`` in the camera's, a ``source`` column saying which."""
    run_t = [float(v) for v in run_cols["t_s"]]
    n_run = len(run_t)
    rows: list[tuple[float, int, list[str]]] = []
    blank_cam = [""] * len(CAMERA_COLUMNS)
    for i in range(n_run):
        rows.append((run_t[i], 0, [run_cols[h][i] for h in run_header] + blank_cam + ["run"]))
    blank_run = [""] * len(run_header)
    for o in result.observations:
        t = float(clock.to_device(o.t_s))
        cam = [_f(o.x_m), _f(o.y_m), _f(o.theta_rad), _f(o.phi0_rad), _f(o.phi1_rad), status(o)]
        run_part = list(blank_run)
        run_part[run_header.index("t_s")] = f"{t:.6f}"
        rows.append((t, 1, run_part + cam + ["camera"]))
    rows.sort(key=lambda r: (r[0], r[1]))
    try:
        with path.open("w", newline="", encoding="ascii") as fh:
            w = csv.writer(fh)
            w.writerow([*run_header, *CAMERA_COLUMNS, "source"])
            for _, _, row in rows:
                w.writerow(row)
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror or exc}") from None
    return len(rows)
