"""``eccbridge track``: the camera as a sensor, offline.

* ``eccbridge track VIDEO --calib C.toml --csv track.csv [--save F.rrd] [--run RUN.csv]``:
  track every frame (one CSV row each, lost frames marked), optionally synchronised to a run's
  device time (the sync LED, else the wheels' motion) and merged with it.
* ``eccbridge track calibrate SOURCE --out C.toml``: from the rig at rest (default), one loose
  marker, a ChArUco clip, or the paper's plain scale; the sync LED's place by hand or found.
* ``eccbridge track markers --out sheet.pdf``: the marker sheet the defaults expect.
* ``eccbridge track simulate --out VIDEO.avi``: film the simulated rig (a profile, the rig at
  rest, or a calibration board), with its truth, run and sync files beside the video (the
  device's own sync output, switched on for the film, its edges recorded).

Every failure is one line and an exit code (README): a broken or unreadable video or
calibration 2 (the frames before a break are still tracked and written), no marker in any frame 9.
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import click
import numpy as np
import numpy.typing as npt

from eccbridge.cli.common import OneLineCommand, OneLineGroup, one_line_errors
from eccbridge.cli.output import Report, json_option
from eccbridge.cli.recordopts import (
    RecordingRequest,
    close_recording,
    open_recording,
    recording_options,
)
from eccbridge.errors import UsageError

U8Array = npt.NDArray[np.uint8]
F = TypeVar("F", bound=Callable[..., Any])
SIM_PORT = "sim://?lockstep=1"


def path_option(
    flag: str, dest: str, help: str, *, metavar: str | None = None, required: bool = False
) -> Callable[[F], F]:
    """A file option (``--calib``, ``--csv``, ``--out``...) as a :class:`~pathlib.Path`; None
    when left out (no ``default=None``: click 8.3 takes it as a value that fills a required
    option)."""
    return click.option(
        flag,
        dest,
        type=click.Path(dir_okay=False, path_type=Path),
        required=required,
        metavar=metavar,
        help=help,
    )


class TrackGroup(OneLineGroup):
    """``track VIDEO ...`` runs the ``video`` subcommand; ``track NAME ...`` the others (after
    any ``-v``/``-q`` of the group's)."""

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        i = 0
        while i < len(args) and re.fullmatch(r"-(v+|q+)|--(verbose|quiet)", args[i]):
            i += 1
        if i < len(args) and args[i] not in self.commands and args[i] not in ("--help", "-h"):
            args = [*args[:i], "video", *args[i:]]
        return super().parse_args(ctx, args)


@click.group(
    cls=TrackGroup,
    help="Track the rig's markers in a video (eccbridge track VIDEO "
    "--calib C.toml), calibrate the camera, print the markers, film the simulated rig.",
)
def command() -> None:
    """The ``track`` group."""


def _need_opencv() -> None:
    from eccbridge.vision.opencv import require_opencv

    require_opencv("eccbridge track")


def _progress(total: int | None, label: str, no_progress: bool) -> Any:
    return click.progressbar(
        length=total or 0,
        label=label,
        file=sys.stderr,
        hidden=no_progress or not sys.stderr.isatty() or not total,
    )


# ---------------------------------------------------------------------- track VIDEO


def _sync_file(path: Path) -> Any:
    """An LED pattern from a sync CSV (``t_s,lit``: the state from each time on; the first row
    the state before the first edge; eccbridge.vision.device_sync writes it)."""
    from eccbridge.vision.offline import numeric, read_csv_columns
    from eccbridge.vision.sync import LedPattern

    _, cols = read_csv_columns(path, "sync file")
    t, lit = numeric(cols, "t_s", path), numeric(cols, "lit", path)
    if len(t) < 2:
        raise UsageError(f"sync file {path} has fewer than two rows")
    if not (np.isfinite(t).all() and (np.diff(t) > 0).all() and np.isin(lit, (0, 1)).all()):
        raise UsageError(f"sync file {path}: times must increase and lit be 0 or 1")
    return LedPattern(tuple(float(v) for v in t[1:]), bool(lit[0]), tuple(bool(v) for v in lit[1:]))


def _fit_clock(
    result: Any,
    calib: Any,
    run_cols: dict[str, list[str]],
    run_path: Path,
    sync_path: Path | None,
    counts_per_rev: int,
) -> Any:
    """The clock fit for ``--run``: the LED when there is one, else the wheels, else the onset."""
    from eccbridge.vision.offline import numeric
    from eccbridge.vision.sync import SyncError, fit_led, fit_onset, fit_wheel

    t = result.array("t_s")
    if sync_path is not None and calib.led is not None:
        return fit_led(t, result.array("led"), _sync_file(sync_path), result.fps)
    run_t = numeric(run_cols, "t_s", run_path)
    counts = np.column_stack(
        (numeric(run_cols, "enc0", run_path), numeric(run_cols, "enc1", run_path))
    )
    for wheel in (0, 1):
        phi = result.array(f"phi{wheel}_rad")
        if np.isfinite(phi).sum() >= 10:
            try:
                return fit_wheel(t, phi, run_t, counts[:, wheel] * (2 * math.pi / counts_per_rev))
            except SyncError:
                continue
    xy = np.column_stack((result.array("x_m"), result.array("y_m")))
    return fit_onset(t, xy, run_t, counts)


def _truth_rows(path: Path) -> dict[int, tuple[float, float, float]]:
    """A simulated video's truth: frame -> (x, y, theta) of the frames that were taken."""
    from eccbridge.vision.offline import numeric, read_csv_columns

    _, cols = read_csv_columns(path, "truth file")
    frame = numeric(cols, "frame", path)
    x, y, th = (numeric(cols, n, path) for n in ("x_m", "y_m", "theta_rad"))
    return {
        int(f): (float(a), float(b), float(c))
        for f, a, b, c in zip(frame, x, y, th, strict=True)
        if math.isfinite(a)
    }


def accuracy_lines(result: Any, truth: dict[int, tuple[float, float, float]]) -> list[str]:
    """Tracked against true: RMS and worst position and heading error, and the worst frame."""
    errs = []
    for o in result.observations:
        g = truth.get(o.index)
        if g is None or not o.found:
            continue
        d = math.hypot(o.x_m - g[0], o.y_m - g[1])
        a = abs(math.degrees((o.theta_rad - g[2] + math.pi) % (2 * math.pi) - math.pi))
        errs.append((d, a, o.index))
    if not errs:
        return ["accuracy: no frame both tracked and known to the truth file"]
    e = np.array(errs)
    worst = e[int(np.argmax(e[:, 0]))]
    worst_a = e[int(np.argmax(e[:, 1]))]
    return [
        f"accuracy: {len(errs)} frames, position RMS {1e3 * math.sqrt((e[:, 0] ** 2).mean()):.3f} "
        f"mm, heading RMS {math.sqrt((e[:, 1] ** 2).mean()):.3f} deg",
        f"worst frame: {int(worst[2])} position {1e3 * worst[0]:.3f} mm; frame {int(worst_a[2])} "
        f"heading {worst_a[1]:.3f} deg",
    ]


def _frames_again(path: Path) -> Iterator[U8Array]:
    from eccbridge.vision.frames import VideoFile

    video = VideoFile(path)
    try:
        while (frame := video.read()) is not None:
            yield frame.image
    finally:
        video.close()


@command.command(
    "video",
    cls=OneLineCommand,
    hidden=True,
    help="Track the markers in VIDEO: one CSV row per frame.",
)
@click.argument("video_path", metavar="VIDEO", type=click.Path(path_type=Path))
@path_option(
    "--calib",
    "calib_path",
    "The camera's calibration (eccbridge track calibrate).",
    metavar="C.toml",
    required=True,
)
@path_option(
    "--csv", "csv_path", "One row per frame (with --run: the run's rows and the camera's, merged)."
)
@path_option(
    "--run",
    "run_path",
    "A run's CSV: put the track on its device time and merge.",
    metavar="RUN.csv",
)
@path_option(
    "--sync",
    "sync_path",
    "The sync LED's pattern (default: RUN.sync.csv if there).",
    metavar="SYNC.csv",
)
@path_option(
    "--truth", "truth_path", "A simulated video's truth: report the accuracy.", metavar="TRUTH.csv"
)
@click.option(
    "--counts-per-rev", type=click.IntRange(1, 1_000_000), default=1920, show_default=True,
    help="Encoder counts per wheel revolution of the rig that wrote --run (its wheel sync).",
)  # fmt: skip
@click.option("--no-progress", is_flag=True, help="No progress bar.")
@recording_options
@json_option
@one_line_errors
def video_command(
    video_path: Path,
    calib_path: Path,
    csv_path: Path | None,
    run_path: Path | None,
    sync_path: Path | None,
    truth_path: Path | None,
    counts_per_rev: int,
    no_progress: bool,
    recording: RecordingRequest,
) -> None:
    """Track, fit the clock, write, record, summarise."""
    _need_opencv()
    from eccbridge.vision import calibration as cal
    from eccbridge.vision.errors import TrackingError, VideoError
    from eccbridge.vision.frames import VideoFile
    from eccbridge.vision.offline import (
        read_csv_columns,
        track_frames,
        write_merged_csv,
        write_track_csv,
    )
    from eccbridge.vision.tracker import Tracker

    calib = cal.load(calib_path)
    run_header: list[str] = []
    run_cols: dict[str, list[str]] = {}
    if run_path is not None:
        run_header, run_cols = read_csv_columns(run_path, "run")
        if "t_s" not in run_cols or "enc0" not in run_cols:
            raise UsageError(f"{run_path} is not a CSV of eccbridge run (no t_s, enc0)")
        from eccbridge.vision.device_sync import sync_path_for

        if sync_path is None and sync_path_for(run_path).is_file():
            sync_path = sync_path_for(run_path)
    truth = _truth_rows(truth_path) if truth_path is not None else None
    video = VideoFile(video_path)
    try:
        calib.check_size(*video.size, what=f"{video_path}")
        tracker = Tracker(calib)
        with _progress(video.frame_count, f"tracking {video_path.name}", no_progress) as bar:
            result = track_frames(video, tracker, on_frame=lambda o, _i: bar.update(1))
    finally:
        video.close()
    n = len(result.observations)
    clock = None
    if run_path is not None and result.found:
        clock = _fit_clock(result, calib, run_cols, run_path, sync_path, counts_per_rev)
    if csv_path is not None:
        if clock is not None:
            write_merged_csv(csv_path, run_header, run_cols, result, clock)
        else:
            write_track_csv(csv_path, result)
    if recording.any:
        _record(video_path, result, calib, clock, run_cols, truth, recording, counts_per_rev)
    if not result.found:
        raise TrackingError(
            f"{video_path}: no case marker ({calib.layout.dictionary} ids "
            f"{[m.id for m in calib.layout.case]}) in any of its {n} frames"
        )
    lost = sum(1 for o in result.observations if not o.found and not o.duplicate)
    dup = sum(1 for o in result.observations if o.duplicate)
    res = [o.residual_px for o in result.observations if o.found]
    speed = n / result.fps / result.cpu_s if result.cpu_s > 0 else math.inf
    report = Report("track")
    report.add("video", {"path": video_path, "width_px": video.size[0],
                         "height_px": video.size[1], "fps": result.fps, "frames": n},
               f"video: {video_path} ({video.size[0]}x{video.size[1]}, {result.fps:g} fps, "
               f"{n} frames)")  # fmt: skip
    median_px = float(np.median(res))
    report.add("tracked", {"frames": result.found, "lost": lost, "duplicates": dup,
                           "reprojection_median_px": median_px},
               f"tracked: {result.found} frames, {lost} lost, {dup} duplicates; reprojection "
               f"median {median_px:.3f} px")  # fmt: skip
    ms = 1e3 * result.cpu_s / max(n, 1)
    report.add("speed", {"x_real_time": speed, "ms_per_frame": ms},
               f"speed: {speed:.1f}x real time ({ms:.2f} ms a frame)")  # fmt: skip
    if clock is not None:
        report.add("sync", clock.summary(), clock.summary())
    if truth is not None:
        accuracy = accuracy_lines(result, truth)
        report.add("accuracy", accuracy)
        for line in accuracy:
            report.note(line)
    if csv_path is not None:
        report.add("csv", csv_path, f"csv: {csv_path}")
    for key, path in (("recording", recording.save), ("mcap", recording.mcap)):
        if path is not None:
            report.add(key, path, f"{key}: {path}")
    report.emit()
    if result.broken is not None:
        kept = f"; the {n} frames before it are tracked" + (f" in {csv_path}" if csv_path else "")
        raise VideoError(f"{video_path}: {result.broken}{kept}")


def _record(
    video_path: Path,
    result: Any,
    calib: Any,
    clock: Any,
    run_cols: dict[str, list[str]],
    truth: dict[int, tuple[float, float, float]] | None,
    request: RecordingRequest,
    counts_per_rev: int,
) -> None:
    """The recording: the run (if any), then the frames (Rerun: with their markers and poses;
    MCAP: the poses)."""
    meta = {"command": "track", "video": str(video_path), "calibration": calib.source}
    if clock is not None:
        meta["sync"] = clock.summary()
    recording = open_recording(request, meta, counts_per_rev=counts_per_rev)
    if recording is None:
        return
    try:
        if recording.rerun is not None:
            from eccbridge.vision.rerun_view import camera_blueprint

            recording.rerun.rec.send_blueprint(camera_blueprint())
        if run_cols:
            from eccbridge.recording.columns import BASE_COLUMNS

            if all(c in run_cols for c in BASE_COLUMNS):
                cols = {
                    k: np.array([float(v) if v else math.nan for v in vals])
                    for k, vals in run_cols.items()
                }
                for k in ("seq", "enc0", "enc1", "flags", "mode0", "mode1"):
                    cols[k] = cols[k].astype(np.int64)
                recording.log_run(cols)
        t_s = result.array("t_s")
        if clock is not None:
            t_s = np.asarray(clock.to_device(t_s), dtype=np.float64)
        if recording.mcap is not None:
            frames = {"t_s": t_s, "frame": np.array([o.index for o in result.observations])}
            for name, field in (("x_m", "x_m"), ("y_m", "y_m"), ("theta_rad", "theta_rad"),
                                ("phi0_rad", "phi0_rad"), ("phi1_rad", "phi1_rad"),
                                ("reproj_px", "residual_px")):  # fmt: skip
                frames[name] = result.array(field)
            recording.log_camera(frames)
        if recording.rerun is not None:
            _log_frames(recording.rerun.rec, video_path, result, calib, t_s, truth)
    finally:
        close_recording(recording)


def _log_frames(
    rec: Any,
    video_path: Path,
    result: Any,
    calib: Any,
    t_s: Any,
    truth: dict[int, tuple[float, float, float]] | None,
) -> None:
    """The frames with the markers found drawn over them, and the poses, to Rerun."""
    from eccbridge.vision.rerun_view import CameraLogger

    led = None if calib.led is None else (calib.led.x_px, calib.led.y_px, calib.led.radius_px)
    logger = CameraLogger(rec, led=led)
    frames = zip(result.observations, t_s.tolist(), _frames_again(video_path), strict=False)
    for obs, t, image in frames:
        logger.log(t, obs, image, truth.get(obs.index) if truth is not None else None)
    logger.flush()


# ---------------------------------------------------------------------- calibrate


def _read_source(path: Path, limit: int) -> tuple[list[U8Array], tuple[int, int]]:
    """The frames of a video (at most ``limit``) or the one picture of an image file."""
    import cv2

    from eccbridge.vision.frames import VideoFile

    if path.suffix.lower() in (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff"):
        read = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if read is None:
            raise UsageError(f"{path}: not a picture this OpenCV can read")
        image = np.asarray(read, dtype=np.uint8)
        h, w = image.shape
        return [image], (w, h)
    video = VideoFile(path)
    frames: list[U8Array] = []
    try:
        while len(frames) < limit and (frame := video.read()) is not None:
            frames.append(frame.image)
    finally:
        video.close()
    if not frames:
        raise UsageError(f"{path}: {video.broken or 'no frames'}")
    return frames, video.size


def _pair(text: str, what: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise UsageError(f"{what}: expected numbers separated by commas, got {text!r}") from None


@command.command(
    "calibrate",
    cls=OneLineCommand,
    help="Calibrate the camera from SOURCE (a video or a picture) into --out C.toml.",
)
@click.argument("source", type=click.Path(path_type=Path))
@path_option("--out", "out_path", "The calibration file to write (TOML).", required=True)
@click.option(
    "--method",
    type=click.Choice(["rig", "marker", "charuco", "scale"]),
    default="rig",
    show_default=True,
    help="rig: the rig standing at its start; marker: one loose "
    "marker on the plane; charuco: a board clip; scale: the paper's plain scale.",
)
@click.option(
    "--model",
    type=click.Choice(["similarity", "homography"]),
    default="similarity",
    show_default=True,
    help="rig/marker: the map fitted (homography for a tilted camera).",
)
@click.option("--marker", "marker_id", type=int, default=None, help="marker: its id.")
@click.option(
    "--marker-size",
    "marker_mm",
    type=float,
    default=None,
    help="marker: its black square's side in mm.",
)
@click.option("--scale", "scale_text", default=None, help="scale: e.g. 60px=10mm.")
@click.option(
    "--board",
    "board_text",
    default="7x5",
    show_default=True,
    help="charuco: squares across x down.",
)
@click.option(
    "--square",
    "square_mm",
    type=float,
    default=40.0,
    show_default=True,
    help="charuco: square side, mm.",
)
@click.option(
    "--board-marker",
    "board_marker_mm",
    type=float,
    default=30.0,
    show_default=True,
    help="charuco: marker side, mm.",
)
@click.option(
    "--board-dictionary",
    default="DICT_5X5_100",
    show_default=True,
    help="charuco: the board's ArUco dictionary.",
)
@click.option(
    "--board-origin",
    default="0,0",
    show_default=True,
    help="charuco: where the flat board's top-left corner is in your frame, X,Y metres.",
)
@click.option(
    "--plane-frame",
    type=int,
    default=-1,
    show_default=True,
    help="charuco: the frame with the board lying flat (negative: from the end).",
)
@click.option(
    "--plane-height",
    "plane_height_m",
    type=float,
    default=0.09,
    show_default=True,
    help="charuco: height of the case's markers above the flat board, metres.",
)
@click.option(
    "--led",
    "led_text",
    default=None,
    help="The sync LED's place in the picture: X,Y[,R] pixels, or auto (find it in "
    "SOURCE, a clip with the LED blinking).",
)
@path_option(
    "--lens",
    "lens_path",
    "rig/marker: correct the lens with this calibration's intrinsics (one made from a "
    "ChArUco clip); best with --model homography for a tilted camera.",
    metavar="C.toml",
)
@click.option(
    "--frames",
    "max_frames",
    type=click.IntRange(1, 100_000),
    default=120,
    show_default=True,
    help="Frames of SOURCE used.",
)
@one_line_errors
def calibrate_command(
    source: Path,
    out_path: Path,
    method: str,
    model: str,
    marker_id: int | None,
    marker_mm: float | None,
    scale_text: str | None,
    board_text: str,
    square_mm: float,
    board_marker_mm: float,
    board_dictionary: str,
    board_origin: str,
    plane_frame: int,
    plane_height_m: float,
    led_text: str | None,
    lens_path: Path | None,
    max_frames: int,
) -> None:
    """Read SOURCE, fit the chosen way, add the LED, save, summarise."""
    _need_opencv()
    from eccbridge.vision import calibration as cal

    frames, size = _read_source(source, max_frames)
    label = f"{source.name}"
    lens: dict[str, Any] = {}
    if lens_path is not None:
        if method not in ("rig", "marker"):
            raise UsageError("--lens goes with --method rig or marker")
        other = cal.load(lens_path)
        other.check_size(*size, what=str(source))
        if other.camera_matrix is None:
            raise UsageError(f"{lens_path} has no intrinsics (make it with --method charuco)")
        lens = {"camera_matrix": other.camera_matrix, "distortion": other.distortion}
        label += f", lens from {lens_path.name}"
    if method == "rig":
        calib = cal.from_rig(frames, size, model=model, source=label, **lens)
    elif method == "marker":
        if marker_id is None or marker_mm is None:
            raise UsageError("--method marker needs --marker ID and --marker-size MM")
        calib = cal.from_marker(
            frames, size, marker_id, marker_mm / 1000, model=model, source=label, **lens
        )
    elif method == "charuco":
        cols, _, rows = board_text.lower().partition("x")
        try:
            board = cal.Board(
                int(cols), int(rows), square_mm / 1000, board_marker_mm / 1000, board_dictionary
            )
        except ValueError:
            raise UsageError(f"--board must be like 7x5, got {board_text!r}") from None
        ox, oy = _pair(board_origin, "--board-origin")[:2]
        calib = cal.from_charuco(
            frames,
            size,
            board,
            plane_frame=plane_frame,
            plane_height_m=plane_height_m,
            origin_m=(ox, oy),
            source=label,
        )
    else:
        if scale_text is None:
            raise UsageError("--method scale needs --scale, e.g. 60px=10mm")
        calib = cal.from_scale(scale_text, *size)
    if led_text is not None:
        if led_text.strip() == "auto":
            led = cal.find_led(frames)
        else:
            v = _pair(led_text, "--led")
            if len(v) not in (2, 3):
                raise UsageError("--led is X,Y or X,Y,R (pixels) or auto")
            led = cal.LedRegion(v[0], v[1], v[2] if len(v) == 3 else 4.0)
        calib = calib.with_led(led)
    calib.save(out_path)
    click.echo(f"calibration: {out_path} ({calib.method}: {calib.source})")
    click.echo(
        f"picture: {calib.width_px}x{calib.height_px}, {calib.px_per_m / 1000:.3f} px/mm "
        f"at the centre, residual {calib.residual_px:.3f} px"
    )
    if calib.led is not None:
        click.echo(
            f"sync LED: at ({calib.led.x_px:.1f}, {calib.led.y_px:.1f}) px, radius "
            f"{calib.led.radius_px:.1f} px"
        )


# ---------------------------------------------------------------------- markers


@command.command(
    "markers",
    cls=OneLineCommand,
    help="Print the marker sheet the defaults expect (PDF or PNG, A4, print at 100 %).",
)
@path_option("--out", "out_path", "FILE.pdf or FILE.png.", required=True)
@click.option("--dpi", type=click.IntRange(72, 1200), default=300, show_default=True)
@one_line_errors
def markers_command(out_path: Path, dpi: int) -> None:
    """Draw and write the sheet."""
    _need_opencv()
    from eccbridge.vision.layout import MarkerLayout
    from eccbridge.vision.sheet import write_sheet

    layout = MarkerLayout()
    write_sheet(out_path, layout, dpi)
    ids = (
        ", ".join(str(m.id) for m in layout.case)
        + "; discs "
        + ", ".join(str(d.id) for d in layout.discs)
    )
    click.echo(f"markers: {out_path} ({layout.dictionary}, case {ids}; A4 at {dpi} dpi)")


# ---------------------------------------------------------------------- simulate


@command.command(
    "simulate",
    cls=OneLineCommand,
    help="Film the simulated rig with the simulated camera into --out VIDEO.avi.",
)
@path_option("--out", "out_path", "The video to write (.avi, Motion-JPEG).", required=True)
@click.option(
    "--profile",
    "profile_spec",
    default=None,
    help="Run this profile while filming (as eccbridge run --profile).",
)
@click.option(
    "--still",
    "still_s",
    type=click.FloatRange(0.05, 600),
    default=None,
    help="Film the rig standing still this long instead (for calibration).",
)
@click.option("--board", is_flag=True, help="Film a ChArUco board clip instead (calibration).")
@click.option(
    "--port",
    default=SIM_PORT,
    show_default=True,
    help="The simulated rig: an in-process lockstep sim:// URL.",
)
@click.option(
    "--camera",
    "camera_opts",
    multiple=True,
    metavar="NAME=VALUE",
    help="A simulated camera option (size, fps, noise, exposure_s, tilt_deg, k1, "
    "drop_rate, offset_s, drift_ppm...; docs/tracking.md).",
)
@path_option("--truth", "truth_path", "Write each frame's true pose (default VIDEO.truth.csv).")
@path_option(
    "--run",
    "run_path",
    "Write the run's telemetry CSV (and the device's sync LED edges, RUN.sync.csv).",
)
@click.option(
    "--tail",
    "tail_s",
    type=click.FloatRange(0, 60),
    default=0.3,
    show_default=True,
    help="Seconds filmed after the profile ends.",
)
@one_line_errors
def simulate_command(
    out_path: Path,
    profile_spec: str | None,
    still_s: float | None,
    board: bool,
    port: str,
    camera_opts: tuple[str, ...],
    truth_path: Path | None,
    run_path: Path | None,
    tail_s: float,
) -> None:
    """Open the simulated rig with the camera on it, run, write the files."""
    _need_opencv()
    from sim_backend.camera.options import spec_from_assignments

    spec = spec_from_assignments(camera_opts)
    if sum((profile_spec is not None, still_s is not None, board)) != 1:
        raise UsageError("give exactly one of --profile, --still or --board")
    if board:
        _film_board(out_path, spec)
        return
    _film_rig(out_path, spec, port, profile_spec, still_s, truth_path, run_path, tail_s)


def _film_board(out_path: Path, spec: Any) -> None:
    from sim_backend.camera.board import board_views
    from sim_backend.camera.video import open_writer

    frames = board_views(spec)
    writer = open_writer(out_path, spec.size, spec.fps, spec.jpeg_quality)
    for image in frames:
        writer.write(image)
    writer.release()
    click.echo(
        f"video: {out_path} ({len(frames)} board views, the last one flat on the floor; "
        f"calibrate with --method charuco --board-origin -0.14,0.10)"
    )


def _film_rig(
    out_path: Path,
    spec: Any,
    port: str,
    profile_spec: str | None,
    still_s: float | None,
    truth_path: Path | None,
    run_path: Path | None,
    tail_s: float,
) -> None:
    from eccbridge import profiles
    from eccbridge import protocol as p
    from eccbridge.recording import CsvWriter
    from eccbridge.rig import Rig, Sample
    from eccbridge.vision.device_sync import device_sync, sync_path_for
    from sim_backend.camera.live import attach
    from sim_backend.camera.video import VideoRecorder

    if not port.startswith("sim://"):
        raise UsageError(f"--port must be an in-process sim:// URL, got {port!r}")
    profile = profiles.load(profile_spec) if profile_spec is not None else None
    first: list[Sample] = []
    sync_lines: list[str] = []
    with Rig.open(port) as rig:
        camera = attach(rig.port, spec, start_index=0)  # the LED: the device's own sync pin
        recorder = VideoRecorder(camera, out_path)
        csv = None
        try:
            truth = rig.info is not None and rig.info.has(p.Capability.GROUND_TRUTH)
            if run_path is not None:
                csv = CsvWriter(run_path, truth=truth)
                rig.add_listener(csv)

            def keep_first(sample: Sample) -> None:
                if not first:
                    first.append(sample)

            rig.add_listener(keep_first)
            rig.reset_encoders()
            rig.set_telemetry(100, ground_truth=truth)
            with device_sync(rig, seed=1 + spec.seed % 0xFFFF) as sync:
                if profile is not None:
                    profiles.run_profile(rig, profile)
                    rig.stop()
                    rig.sleep(tail_s)
                else:
                    rig.sleep(still_s or 0.0)
            if sync is None:
                sync_lines.append("sync output: none (the device has no SYNC_OUTPUT); LED dark")
            elif run_path is not None:
                sync.write(sync_path_for(run_path))
                sync_lines.append(sync.summary(sync_path_for(run_path)))
        finally:
            if csv is not None:
                rig.remove_listener(csv)
                csv.close()
            recorder.close()
    shift = -first[0].telemetry.t_us / 1e6 if first else 0.0  # device time -> the run's t_s
    truth_out = truth_path or out_path.with_suffix(".truth.csv")
    recorder.write_truth(truth_out, shift)
    click.echo(
        f"video: {out_path} ({spec.width_px}x{spec.height_px}, {spec.fps:g} fps, "
        f"{len(recorder.rows)} frames, {camera.dropped} dropped)"
    )
    click.echo(f"truth: {truth_out}")
    if run_path is not None:
        click.echo(f"run: {run_path}")
    for line in sync_lines:
        click.echo(line)
