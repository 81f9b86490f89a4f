"""Live pose sources for the host's control loop: a camera, or poses sent by another program.

Both are :data:`~eccbridge.control.loop.PoseSource` callables (the latest telemetry sample in,
the latest :class:`~eccbridge.control.loop.Pose` out) fed by a thread of their own, so a slow
camera or a late packet never delays the rig's reader, its telemetry or its watchdog. Each
measures staleness on the rig's clock: when the body has not been seen for ``lost_after_s``
(or never within ``first_pose_s``), the call raises :class:`~eccbridge.vision.errors.TrackingError`
with the reason, and the control loop stops the wheels on its way out.

:class:`CameraPoseSource` grabs and tracks frames; it measures each frame's latency from the
moment the frame source hands it over to the moment its pose is published (median and worst
in :meth:`CameraPoseSource.summary`, logged at the end), and gives the body's speed from the last
frames so that a controller can look ahead. Without a calibration it makes one from its first
frames, the rig standing at its start (:func:`~eccbridge.vision.calibration.from_rig`).
"""

from __future__ import annotations

import logging
import math
import statistics
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from eccbridge.control.loop import Pose
from eccbridge.rig import Sample
from eccbridge.vision.errors import TrackingError

if TYPE_CHECKING:
    from eccbridge.vision.calibration import Calibration
    from eccbridge.vision.frames import FrameSource
    from eccbridge.vision.rerun_view import CameraLogger
    from eccbridge.vision.tracker import Observation, Tracker

log = logging.getLogger(__name__)

SPEED_WINDOW_S = 0.05
"""The body's speed is the slope of its position over this much of the latest frames."""
STILL_WINDOW_S = 0.1
"""The body is still when its positions over this much of the latest frames agree..."""
STILL_PX = 0.4
"""... to within this many pixels (and 0.2 mm): the tracking's noise, not a motion."""


class StalePose:
    """Bookkeeping shared by the live sources: the latest pose, and how stale it may get."""

    def __init__(
        self,
        name: str,
        clock: Callable[[], float],
        lost_after_s: float,
        first_pose_s: float,
        describe: Callable[[], str] = lambda: "nothing received",
    ) -> None:
        self.name = name
        self.describe = describe
        self.clock = clock
        self.lost_after_s = lost_after_s
        self.first_pose_s = first_pose_s
        self.started_s = clock()
        self.pose: Pose | None = None
        self.seen_s: float | None = None
        self.error: BaseException | None = None
        self.ended = False

    def publish(self, pose: Pose) -> None:
        """A new pose, seen now."""
        self.pose = pose
        self.seen_s = self.clock()

    def check(self) -> Pose | None:
        """The latest pose; raises when the source failed or the pose is too old."""
        if self.error is not None:
            raise self.error
        now = self.clock()
        if self.seen_s is None:
            if self.ended:
                raise TrackingError(f"{self.name} ended before the body was seen")
            if now - self.started_s > self.first_pose_s:
                raise TrackingError(
                    f"{self.name}: no pose within {self.first_pose_s:g} s "
                    f"({self.describe()}); wheels stopped"
                )
            return None
        age = now - self.seen_s
        if age > self.lost_after_s:
            p = self.pose
            where = f" (last at x {p.x_m:+.4f} m, y {p.y_m:+.4f} m)" if p is not None else ""
            cause = "ended" if self.ended else "lost"
            raise TrackingError(
                f"{self.name}: the body was {cause} {age:.2f} s ago, longer than the "
                f"{self.lost_after_s:g} s allowed{where}; wheels stopped"
            )
        return self.pose


class CameraPoseSource:
    """Frames from ``frames`` tracked on a thread; the body's latest pose for the loop."""

    def __init__(
        self,
        frames: FrameSource,
        calib: Calibration | None,
        *,
        clock: Callable[[], float],
        name: str = "camera",
        lost_after_s: float = 0.5,
        first_pose_s: float = 5.0,
        calibrate_frames: int = 30,
        recorder: CameraLogger | None = None,
        device_time: Callable[[float], float] | None = None,
    ) -> None:
        self.frames = frames
        self.calib = calib
        self.name = name
        self.state = StalePose(name, clock, lost_after_s, first_pose_s, self._seen)
        self.calibrate_frames = calibrate_frames
        self.recorder = recorder
        self.device_time = device_time
        self.latencies_s: list[float] = []
        self.cpu_s: list[float] = []
        """The tracking thread's CPU time of each frame: its latency on an idle core (the rest of
        a latency is waiting for a core, on a loaded machine)."""
        self.frames_seen = 0
        self.frames_found = 0
        self.first: Pose | None = None
        self._tracker: Tracker | None = None
        self._px_per_m = 1000.0
        self._history: deque[tuple[float, float, float]] = deque()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"eccbridge-{name}", daemon=True)

    def _seen(self) -> str:
        return f"{self.frames_seen} frames, the case in {self.frames_found}"

    def start(self) -> CameraPoseSource:
        """Start grabbing (returns self)."""
        self._thread.start()
        return self

    def __call__(self, sample: Sample | None) -> Pose | None:
        """The latest pose (the control loop's :data:`PoseSource`)."""
        return self.state.check()

    # ------------------------------------------------------------------ the grabbing thread

    def _run(self) -> None:
        try:
            self._tracker = self._make_tracker()
            while not self._stop.is_set():
                frame = self.frames.read(0.5)
                if frame is None:
                    if self._stop.is_set():
                        return
                    continue
                self._track(frame.image, frame.index, frame.t_s)
        except BaseException as exc:  # reported to the control loop by the next call
            self.state.error = exc
        finally:
            self.state.ended = True

    def _make_tracker(self) -> Tracker:
        from eccbridge.vision import calibration as cal
        from eccbridge.vision.tracker import Tracker

        if self.calib is None:
            still: list[npt.NDArray[np.uint8]] = []
            while len(still) < self.calibrate_frames and not self._stop.is_set():
                frame = self.frames.read(0.5)
                if frame is not None:
                    still.append(frame.image)
            self.calib = cal.from_rig(still, self.frames.size, source=f"{self.name}'s first frames")
            log.info(
                "%s: calibrated from the rig at rest: %s, residual %.3f px",
                self.name,
                self.calib.source,
                self.calib.residual_px,
            )
        self.calib.check_size(*self.frames.size, what=self.name)
        self._px_per_m = self.calib.px_per_m
        return Tracker(self.calib)

    def _track(self, image: object, index: int, t_cam_s: float) -> None:
        assert self._tracker is not None
        got, cpu = time.perf_counter(), time.thread_time()
        arrived = self.state.clock()
        obs = self._tracker.track(np.asarray(image), index, t_cam_s)
        self.frames_seen += 1
        if obs.found:
            self.frames_found += 1
            pose = self._pose(obs, arrived)
            if self.first is None:
                self.first = pose
            self.state.publish(pose)
        latency = time.perf_counter() - got
        self.latencies_s.append(latency)
        self.cpu_s.append(time.thread_time() - cpu)
        if self.recorder is not None:
            self._record(arrived, obs, image, latency)

    def _record(self, t_s: float, obs: Observation, image: object, latency_s: float) -> None:
        recorder = self.recorder
        assert recorder is not None
        t = self.device_time(t_s) if self.device_time is not None else t_s
        try:
            recorder.log(t, obs, np.asarray(image, dtype=np.uint8))
            recorder.log_latency(t, latency_s)
        except Exception as exc:  # the recording may fail, never the run
            log.warning("%s: the recording stopped: %s", self.name, exc)
            self.recorder = None

    def _pose(self, obs: Observation, t_s: float) -> Pose:
        """The pose with the body's speed along x (the slope over the last frames) and whether
        it is still (its last positions agree within the tracking's noise): a controller must
        not take the noise of a resting body for motion."""
        hist = self._history
        hist.append((t_s, obs.x_m, obs.y_m))
        while len(hist) > 2 and hist[0][0] < t_s - max(SPEED_WINDOW_S, STILL_WINDOW_S):
            hist.popleft()
        recent = [h for h in hist if h[0] >= t_s - SPEED_WINDOW_S]
        vx = None
        if len(recent) >= 2 and recent[-1][0] > recent[0][0]:
            ts = [h[0] for h in recent]
            tm = statistics.fmean(ts)
            den = sum((t - tm) ** 2 for t in ts)
            xm = statistics.fmean(h[1] for h in recent)
            vx = sum((h[0] - tm) * (h[1] - xm) for h in recent) / den if den > 0 else None
        still = None
        if len(hist) >= 3 and hist[-1][0] - hist[0][0] >= 0.8 * STILL_WINDOW_S:
            limit = max(0.0002, STILL_PX / self._px_per_m)
            xs, ys = [h[1] for h in hist], [h[2] for h in hist]
            still = max(xs) - min(xs) < limit and max(ys) - min(ys) < limit
        return Pose(t_s, obs.x_m, obs.y_m, obs.theta_rad, vx, still)

    # ------------------------------------------------------------------ the end

    def close(self) -> None:
        """Stop grabbing, release the frames (idempotent); log the latency."""
        self._stop.set()
        self.frames.close()
        if self._thread.is_alive():
            self._thread.join(5.0)
        if self.recorder is not None:
            try:
                self.recorder.flush()
            except Exception as exc:
                log.warning("%s: the recording stopped: %s", self.name, exc)
        if self.latencies_s:
            log.info("%s: %s", self.name, self.summary())

    def latency_ms(self) -> tuple[float, float, float]:
        """Median, 95th percentile and worst frame-to-pose latency in ms (NaN without frames)."""
        if not self.latencies_s:
            return math.nan, math.nan, math.nan
        s = sorted(self.latencies_s)
        return (
            1e3 * statistics.median(s),
            1e3 * s[min(len(s) - 1, int(0.95 * len(s)))],
            1e3 * s[-1],
        )

    def summary(self) -> str:
        """One line: frames, found, displacement seen, latency."""
        med, p95, worst = self.latency_ms()
        moved = ""
        a, b = self.first, self.state.pose
        if a is not None and b is not None:
            moved = (
                f", moved x {b.x_m - a.x_m:+.4f} m, y {b.y_m - a.y_m:+.4f} m, heading "
                f"{math.degrees(b.theta_rad - a.theta_rad):+.2f} deg"
            )
        return (
            f"{self.name}: {self.frames_seen} frames, the case found in {self.frames_found}"
            f"{moved}; frame-to-pose latency median {med:.1f} ms, 95% {p95:.1f} ms, "
            f"max {worst:.1f} ms"
        )
