"""``--pose``, ``--calib`` and ``--pose-lost``, shared by ``goto`` and ``run``.

:func:`open_pose` turns the options into a running pose source for the control loop (the
simulated rig's ground truth by default, a camera, the simulated camera or UDP; see
:mod:`eccbridge.vision.sources`), and closes it on every way out. OpenCV and the simulator are
imported only when a camera asks for them; ``camera:sim`` puts the simulated camera on the
device behind the rig's in-process ``sim://`` port (the host's only import of ``sim_backend``
here, inside the function).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import click

from eccbridge.errors import UsageError
from eccbridge.vision.sources import POSE_HELP, PoseSpec, parse_pose

if TYPE_CHECKING:  # imported where used: run and goto start as fast as before without --pose
    from eccbridge.control.loop import Pose, PoseSource
    from eccbridge.recording.rerun_logger import RerunLogger
    from eccbridge.rig import Rig, Sample
    from eccbridge.vision.live import StalePose

F = TypeVar("F", bound=Callable[..., Any])
POSE_COLUMNS = ("pose_x_m", "pose_y_m", "pose_theta_rad")


def pose_options(func: F) -> F:
    """``--pose SOURCE``, ``--calib FILE.toml`` and ``--pose-lost S``."""
    func = click.option(
        "--pose-lost",
        "pose_lost_s",
        type=click.FloatRange(0.01, 60.0),
        default=0.5,
        show_default=True,
        help="Stop the wheels when the pose source has not seen the body for this long (s).",
    )(func)
    func = click.option(
        "--calib",
        "calib_path",
        type=click.Path(dir_okay=False, path_type=Path),
        default=None,
        metavar="FILE.toml",
        help="Camera calibration (eccbridge track calibrate); without it a camera calibrates "
        "from its first frames, the rig standing at its start.",
    )(func)
    return click.option(
        "--pose", "pose_text", default="truth", show_default=True, metavar="SOURCE", help=POSE_HELP
    )(func)


@dataclass
class OpenedPose:
    """A running pose source, what it is called, and how it ends."""

    spec: PoseSpec
    given: PoseSource | None = None
    """The running source (None: the ground truth, looked up when asked for)."""
    summary: Callable[[], str] = lambda: ""
    latest: Callable[[], Pose | None] = lambda: None
    attach: Callable[[RerunLogger], None] | None = None
    state: StalePose | None = None
    sync_line: Callable[[], str] = lambda: ""
    """The device's sync output: its edges so far and their file."""

    def record_to(self, recording: RerunLogger | None) -> None:
        """Send the camera's frames to ``recording`` too (nothing for other sources)."""
        if recording is not None and self.attach is not None:
            self.attach(recording)

    @property
    def source(self) -> PoseSource:
        """The control loop's :data:`~eccbridge.control.loop.PoseSource`."""
        if self.given is not None:
            return self.given
        from eccbridge.control.loop import truth_pose

        return truth_pose

    @property
    def label(self) -> str:
        """How summaries name the source."""
        return self.spec.label

    @property
    def is_truth(self) -> bool:
        """Whether this is the simulated rig's ground truth (no source to run)."""
        return self.spec.kind == "truth"

    def csv_columns(self) -> dict[str, Any]:
        """Keyword arguments for :class:`~eccbridge.recording.CsvWriter`: the pose columns
        (the source's latest pose at each telemetry row; NaN before the first)."""
        if self.is_truth:
            return {}

        def values(sample: Sample) -> tuple[float, ...]:
            p = self.latest()
            return (math.nan,) * 3 if p is None else (p.x_m, p.y_m, p.theta_rad)

        return {"extra_columns": POSE_COLUMNS, "extra": values}

    def wait_first(self, rig: Rig) -> None:
        """Wait (on the rig's clock) until the source has seen the body, or raise why not:
        a controller should start with a pose, and a source that never sees the body should
        say so itself rather than leave the controller to find no pose."""
        st = self.state
        if st is None:
            return
        rig.wait_for(lambda: st.seen_s is not None or st.error is not None or st.ended,
                     st.first_pose_s + 0.1)  # fmt: skip
        while st.check() is None:  # not seen within first_pose_s: check() raises
            rig.sleep(0.05)

    def summary_lines(self) -> list[str]:
        """The source's own summary (frames, latency...) as lines; none for the ground truth."""
        return [text for text in (self.summary(), self.sync_line()) if text]

    def __post_init__(self) -> None:
        def watchdog(sample: Sample) -> None:
            if not self.is_truth:
                self.source(sample)

        self.watchdog = watchdog
        """A rig listener that raises when the source lost the body (``run``: the rig then
        reports it at its next check and the wheels stop); one object, so that it can be
        removed again."""


class _DeviceTime:
    """Rig clock to the telemetry's device time (the recordings' timeline), learnt from the
    samples: the smallest ``clock - t_s`` seen (the least delayed sample)."""

    def __init__(self, rig: Rig) -> None:
        self.rig = rig
        self.offset = math.inf

    def __call__(self, sample: Sample) -> None:
        self.offset = min(self.offset, self.rig.clock() - sample.t_s)

    def to_device(self, t_rig_s: float) -> float:
        return t_rig_s - (self.offset if math.isfinite(self.offset) else 0.0)


@contextlib.contextmanager
def open_pose(
    rig: Rig,
    pose_text: str,
    calib_path: Path | None,
    lost_s: float,
    *,
    recording: RerunLogger | None = None,
    sync_csv: Path | None = None,
) -> Iterator[OpenedPose]:
    """The pose source ``--pose`` names, started; closed (and summarised in the log) on exit.

    With a camera, a device with the sync output (docs/protocol.md 3.1) blinks its LED in the
    camera's view meanwhile, and its edges go to the sync file beside ``sync_csv`` (the run's
    CSV: ``RUN.sync.csv``), which ``eccbridge track VIDEO --run RUN.csv`` fits a video of the
    run against.
    """
    spec = parse_pose(pose_text)
    if spec.kind == "truth":
        if calib_path is not None:
            raise UsageError("--calib goes with a camera (--pose camera:N or camera:sim)")
        yield OpenedPose(spec)
        return
    if spec.kind == "udp":
        from eccbridge.vision.udp import UdpPoseSource

        udp = UdpPoseSource(spec.port, spec.target, clock=rig.clock, lost_after_s=lost_s).start()
        try:
            opened = OpenedPose(spec, udp, udp.summary, lambda: udp.state.pose, state=udp.state)
            opened.wait_first(rig)
            yield opened
        finally:
            udp.close()
        return
    with _camera(rig, spec, calib_path, lost_s, recording) as opened, _sync(rig, sync_csv) as line:
        opened.sync_line = line
        yield opened


@contextlib.contextmanager
def _sync(rig: Rig, csv_path: Path | None) -> Iterator[Callable[[], str]]:
    """The device's sync output on, its edges written to ``csv_path``'s sync file on the way
    out (also when the run fails); yields the summary line (empty without a sync output)."""
    from eccbridge.vision.device_sync import device_sync, sync_path_for

    path = None if csv_path is None else sync_path_for(csv_path)
    with device_sync(rig) as log:
        try:
            yield (lambda: "") if log is None else (lambda: log.summary(path))
        finally:
            if log is not None and path is not None:
                log.write(path)


@contextlib.contextmanager
def _camera(
    rig: Rig, spec: PoseSpec, calib_path: Path | None, lost_s: float, recording: RerunLogger | None
) -> Iterator[OpenedPose]:
    from eccbridge.vision.opencv import require_opencv

    require_opencv(f"--pose {spec.kind if spec.kind == 'camera' else 'camera:sim'}")
    from eccbridge.vision import calibration as cal
    from eccbridge.vision.frames import CameraFrames, FrameSource
    from eccbridge.vision.live import CameraPoseSource
    from eccbridge.vision.rerun_view import CameraLogger, camera_blueprint

    calib = cal.load(calib_path) if calib_path is not None else None
    frames: FrameSource
    if spec.kind == "sim":
        from sim_backend.camera import live as sim_live
        from sim_backend.camera.options import spec_from_query

        frames = sim_live.attach(rig.port, spec_from_query(spec.target))
        name = "camera:sim"
    else:
        frames = CameraFrames(spec.target)
        name = f"camera:{spec.target}"
    device_time = _DeviceTime(rig)
    rig.add_listener(device_time)
    try:
        if calib is not None:
            calib.check_size(*frames.size, what=name)
        source = CameraPoseSource(
            frames,
            calib,
            clock=rig.clock,
            name=name,
            lost_after_s=lost_s,
            device_time=device_time.to_device,
        )
    except BaseException:
        frames.close()
        rig.remove_listener(device_time)
        raise

    def attach(recording: RerunLogger) -> None:
        recording.rec.send_blueprint(camera_blueprint())
        led = source.calib.led if source.calib is not None else None
        box = None if led is None else (led.x_px, led.y_px, led.radius_px)
        source.recorder = CameraLogger(recording.rec, led=box)

    opened = OpenedPose(spec, source, source.summary, lambda: source.state.pose, attach,
                        source.state)  # fmt: skip
    opened.record_to(recording)
    source.start()
    try:
        opened.wait_first(rig)
        yield opened
    finally:
        rig.remove_listener(device_time)
        source.close()
