"""A recorded run as arrays: the columns identification needs, checked once, named when missing.

The run is the CSV of ``eccbridge run`` (docs/host.md: ``t_s, seq, enc0, enc1, ..., duty0,
duty1, ...`` and, from a rig with a pose source, ``x_m, y_m, theta_rad``), or the run and a
tracked video merged by ``eccbridge track VIDEO --run RUN.csv`` (a ``source`` column: the run's
rows, and the camera's with ``cam_x_m, cam_y_m, cam_theta_rad, cam_status``; docs/tracking.md).
The body's pose can also come from a separate track CSV on device time (``t_s, x_m`` and
optionally ``y_m, theta_rad``, as ``eccbridge track --csv`` writes it). Rows whose status is not
``ok`` (lost, or a duplicate frame), marked lost, or holding ``nan`` are dropped, never filled in.
Every problem is one :class:`~eccbridge.errors.UsageError` line that names the file and what is
missing, because a fit on half-read data would be a number without meaning.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from eccbridge.errors import UsageError

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

PWM_LEVELS = 255
"""The H-bridge's PWM resolution: the firmware applies ``round(|d|*255)/255`` with d's sign."""


SYNC_FIRST = (
    "put the track on the run's clock first (eccbridge track VIDEO --run RUN.csv --csv M.csv) "
    "and fit M.csv"
)

DEFAULT_COUNTS_PER_REV = 1920
"""Encoder counts per revolution of the simulated rig (the CSV does not record it)."""


@dataclass(frozen=True, slots=True)
class Pose:
    """The body's measured pose at its own times (rows without a position dropped)."""

    t_s: FloatArray
    x_m: FloatArray
    y_m: FloatArray | None
    theta_rad: FloatArray | None
    source: str


@dataclass(frozen=True, slots=True)
class RunData:
    """One run: telemetry rows (device time) and, if known, the body's pose.

    ``counts0``/``counts1`` are the encoder counts, ``duty0``/``duty1`` the duties as the
    H-bridge applies them (8-bit PWM), each row's duty holding from its time until the next
    control tick at least.
    """

    path: str
    t_s: FloatArray
    counts0: IntArray
    counts1: IntArray | None
    duty0: FloatArray
    duty1: FloatArray | None
    counts_per_rev: int
    pose: Pose | None

    @property
    def duration_s(self) -> float:
        """Time from the first to the last row."""
        return float(self.t_s[-1] - self.t_s[0])

    @property
    def resolution_rad(self) -> float:
        """The wheel angle of one encoder count."""
        return 2.0 * math.pi / self.counts_per_rev

    def angle_rad(self, wheel: int = 0) -> FloatArray:
        """Wheel angle from the counts: the centre of each count's interval (as the encoder)."""
        counts = self.counts0 if wheel == 0 else self.counts1
        if counts is None:
            raise UsageError(f"{self.path} has no encoder column enc{wheel}")
        return (counts.astype(np.float64) + 0.5) * self.resolution_rad

    def duty(self, wheel: int = 0) -> FloatArray:
        """Wheel ``wheel``'s applied duty per row."""
        d = self.duty0 if wheel == 0 else self.duty1
        if d is None:
            raise UsageError(f"{self.path} has no duty column duty{wheel}")
        return d

    def with_pose(self, pose: Pose | None) -> RunData:
        """The same run with another pose source."""
        return RunData(
            self.path,
            self.t_s,
            self.counts0,
            self.counts1,
            self.duty0,
            self.duty1,
            self.counts_per_rev,
            pose,
        )


Q15 = 32767.0


def require_wheel0_motion(run: RunData) -> None:
    """A UsageError unless wheel 0's encoder moved (at least 8 counts)."""
    turned = int(np.max(run.counts0) - np.min(run.counts0))
    if turned < 8:
        raise UsageError(f"no motion in {run.path}: wheel 0's encoder moved {turned} counts")


def applied_duty(duty: FloatArray) -> FloatArray:
    """The duty the H-bridge applies: 8-bit PWM of ``|d|``, rounded half up, with d's sign.

    The firmware rounds its own single-precision duty, ``round(|float32(d)|*255)``, and the
    telemetry reports the duty in Q15 (1/32767 steps), which loses which side of a tie a duty
    such as 0.3 (76.5000003/255) or 0.7 (178.4999997/255) was on. A duty within half a Q15 step
    of a four-decimal number is taken to be that number (what profiles and commands send),
    and its float32 value is rounded as the firmware does.
    """
    snapped = np.round(duty, 4)
    near = np.abs(duty - snapped) <= 0.5 / Q15 + 1e-12
    d = np.where(near, snapped, duty).astype(np.float32).astype(np.float64)
    steps = np.floor(np.abs(d) * PWM_LEVELS + 0.5)
    out: FloatArray = np.sign(d) * steps / PWM_LEVELS
    return out


def _read_table(path: Path, what: str) -> tuple[list[str], list[list[str]]]:
    if path.exists() and not path.is_file():  # a directory, or a device that never ends
        raise UsageError(f"cannot read {what} {path}: not a regular file")
    try:
        fh = path.open(newline="", encoding="ascii")
    except OSError as exc:
        raise UsageError(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    with fh:
        try:
            reader = csv.reader(fh)
            header = [h.strip() for h in next(reader, [])]
            rows = [r for r in reader if r]
        except (csv.Error, UnicodeDecodeError) as exc:
            raise UsageError(f"{what} {path} is not a readable CSV: {exc}") from None
    if not header:
        raise UsageError(f"{what} {path} is empty")
    return header, rows


def _column(
    header: list[str],
    rows: list[list[str]],
    name: str,
    path: Path,
    *,
    need: str | None,
    blank_is_nan: bool = False,
) -> FloatArray | None:
    """Column ``name`` as floats; if missing None, or (``need``) a UsageError saying what for.

    An empty field is an error, or NaN with ``blank_is_nan`` (a pose a tracker did not find).
    """
    if name not in header:
        if need is None:
            return None
        raise UsageError(f"{path} has no column {name} (needed for {need})")
    j = header.index(name)
    out = np.empty(len(rows), dtype=np.float64)
    for i, row in enumerate(rows):
        try:
            text = row[j]
            out[i] = math.nan if blank_is_nan and not text.strip() else float(text)
        except IndexError:
            raise UsageError(f"{path}:{i + 2}: too few fields (no {name})") from None
        except ValueError:
            raise UsageError(f"{path}:{i + 2}: {name} is not a number: {row[j]!r}") from None
    return out


def _text_column(header: list[str], rows: list[list[str]], name: str) -> list[str] | None:
    if name not in header:
        return None
    j = header.index(name)
    return [row[j].strip() if j < len(row) else "" for row in rows]


def _pose_from(
    header: list[str],
    rows: list[list[str]],
    path: Path,
    t: FloatArray,
    source: str,
    prefix: str = "",
) -> Pose | None:
    """The pose in columns ``{prefix}x_m`` (``y_m``, ``theta_rad``, ``status``) of ``rows``."""
    x = _column(header, rows, prefix + "x_m", path, need=None, blank_is_nan=True)
    if x is None:
        return None
    y = _column(header, rows, prefix + "y_m", path, need=None, blank_is_nan=True)
    th = _column(header, rows, prefix + "theta_rad", path, need=None, blank_is_nan=True)
    keep = np.isfinite(x)
    lost = _column(header, rows, "lost", path, need=None) if not prefix else None
    if lost is not None:
        keep &= lost == 0
    status = _text_column(header, rows, prefix + "status")
    if status is not None:  # the tracker's: ok, lost, or duplicate (a frame filled in twice)
        keep &= np.array([v == "ok" for v in status], dtype=bool)
    if y is not None:
        keep &= np.isfinite(y)
    if th is not None:
        keep &= np.isfinite(th)
    if not np.any(keep):
        raise UsageError(f"{path}: no row has a position (x_m is nan or lost everywhere)")
    return Pose(
        t[keep], x[keep], None if y is None else y[keep], None if th is None else th[keep], source
    )


def _check_times(t: FloatArray, path: Path) -> None:
    if not np.all(np.isfinite(t)):
        raise UsageError(f"{path}: t_s has a value that is not finite")
    if t.size > 1 and not np.all(np.diff(t) > 0.0):
        i = int(np.argmax(np.diff(t) <= 0.0))
        raise UsageError(f"{path}:{i + 3}: t_s does not increase ({t[i]:.6f} then {t[i + 1]:.6f})")


def load_run(
    path: str | Path,
    *,
    track: str | Path | None = None,
    counts_per_rev: int = DEFAULT_COUNTS_PER_REV,
) -> RunData:
    """Read a run CSV (and a track CSV for the pose, which then replaces the run's own)."""
    path = Path(path)
    if isinstance(counts_per_rev, bool) or counts_per_rev <= 0:
        raise UsageError(f"counts per revolution must be a positive integer, got {counts_per_rev}")
    header, rows = _read_table(path, "run")
    camera_rows: list[list[str]] = []
    source = _text_column(header, rows, "source")
    if source is not None:  # eccbridge track VIDEO --run RUN.csv: the run's and camera's rows
        camera_rows = [r for r, s in zip(rows, source, strict=True) if s == "camera"]
        rows = [r for r, s in zip(rows, source, strict=True) if s == "run"]
    if not rows:
        raise UsageError(f"run {path} has a header but no rows")
    t = _column(header, rows, "t_s", path, need="the time of each row")
    enc0 = _column(header, rows, "enc0", path, need="wheel 0's angle")
    duty0 = _column(header, rows, "duty0", path, need="wheel 0's motor duty")
    assert t is not None and enc0 is not None and duty0 is not None
    _check_times(t, path)
    enc1 = _column(header, rows, "enc1", path, need=None)
    duty1 = _column(header, rows, "duty1", path, need=None)
    for name, arr in (("duty0", duty0), ("duty1", duty1)):
        if arr is not None and not np.all(np.abs(arr) <= 1.0 + 1e-6):
            raise UsageError(f"{path}: {name} has values outside [-1, 1]")
    pose = _pose_from(header, rows, path, t, f"{path} (x_m)")
    if camera_rows:
        tc = _column(header, camera_rows, "t_s", path, need="the camera's device time")
        assert tc is not None
        _check_times(tc, path)
        pose = _pose_from(header, camera_rows, path, tc, f"{path} (camera)", prefix="cam_")
        if pose is None:
            raise UsageError(f"{path} has camera rows but no column cam_x_m")
    if track is not None:
        tpath = Path(track)
        th, trows = _read_table(tpath, "track")
        tt = _column(
            th,
            trows,
            "t_s",
            tpath,
            need=f"the device time of each pose; {SYNC_FIRST}",
            blank_is_nan=True,
        )
        _column(th, trows, "x_m", tpath, need="the body's position", blank_is_nan=True)
        assert tt is not None
        if np.any(np.isnan(tt)):
            raise UsageError(f"{tpath}: t_s is empty (the track is on video time); {SYNC_FIRST}")
        _check_times(tt, tpath)
        pose = _pose_from(th, trows, tpath, tt, str(tpath))
    return RunData(
        str(path),
        t,
        enc0.astype(np.int64),
        None if enc1 is None else enc1.astype(np.int64),
        applied_duty(duty0),
        None if duty1 is None else applied_duty(duty1),
        counts_per_rev,
        pose,
    )
