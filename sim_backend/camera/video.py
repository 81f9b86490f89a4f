"""The simulated camera's video file: frames written as they come, and the truth beside them.

:class:`VideoRecorder` is a :class:`~.live.LiveCamera`'s consumer on its own thread. It writes
each frame to a Motion-JPEG AVI (``cv2.VideoWriter``; the headless OpenCV wheel writes it without
system codecs) at the camera's rate; a frame the camera dropped is filled with the one before, as
a recorder with a fixed frame rate does, so that a frame's place in the file stays its time. It
keeps, per frame, the truth the simulation knows (:class:`TruthRow`), for tests and for the
tracked-against-true comparison in the recordings.
"""

from __future__ import annotations

import csv
import math
import os
import threading
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from eccbridge.errors import UsageError

from .live import CameraFrame, LiveCamera

os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

TRUTH_COLUMNS = (
    "frame",
    "t_cam_s",
    "t_dev_s",
    "x_m",
    "y_m",
    "theta_rad",
    "phi0_rad",
    "phi1_rad",
    "led",
    "dropped",
)


@dataclass(frozen=True, slots=True)
class TruthRow:
    """What the simulation knows of one frame of the file."""

    frame: int
    t_cam_s: float
    t_dev_s: float
    x_m: float
    y_m: float
    theta_rad: float
    phi0_rad: float
    phi1_rad: float
    led: float
    dropped: bool

    @classmethod
    def of(cls, f: CameraFrame) -> TruthRow:
        """The row of a frame that was taken."""
        g = f.truth
        return cls(
            f.index,
            f.t_s,
            f.t_dev_s,
            g.x_m,
            g.y_m,
            g.theta_rad,
            g.phi0_rad,
            g.phi1_rad,
            f.led,
            False,
        )


def open_writer(path: Path, size: tuple[int, int], fps: float, quality: int) -> cv2.VideoWriter:
    """A grey Motion-JPEG writer; a path that cannot be written is a usage error."""
    try:
        with path.open("wb"):
            pass
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror or exc}") from None
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), fps, size, isColor=False)
    if not writer.isOpened():
        raise UsageError(f"cannot write a video to {path} (use a .avi name)")
    writer.set(cv2.VIDEOWRITER_PROP_QUALITY, quality)
    return writer


class VideoRecorder:
    """Reads ``camera`` on a thread and writes ``path`` (see the module notes)."""

    def __init__(self, camera: LiveCamera, path: Path) -> None:
        self.camera = camera
        self.path = path
        spec = camera.spec
        self._writer = open_writer(path, spec.size, spec.fps, spec.jpeg_quality)
        self.rows: list[TruthRow] = []
        self.error: BaseException | None = None
        self._last: npt.NDArray[np.uint8] | None = None
        self._thread = threading.Thread(target=self._run, name="sim-camera-video", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            while True:
                frame = self.camera.read()
                if frame is None:
                    return
                self._write(frame)
        except Exception as exc:  # reported by close(); the simulation goes on
            self.error = exc

    def _write(self, frame: CameraFrame) -> None:
        expected = self.rows[-1].frame + 1 if self.rows else frame.index
        for missing in range(expected, frame.index):
            if self._last is not None:
                self._writer.write(self._last)
            self.rows.append(
                TruthRow(
                    missing,
                    missing / self.camera.fps,
                    math.nan,
                    math.nan,
                    math.nan,
                    math.nan,
                    math.nan,
                    math.nan,
                    math.nan,
                    True,
                )
            )
        self._writer.write(frame.image)
        self._last = frame.image
        self.rows.append(TruthRow.of(frame))

    def close(self) -> None:
        """Stop the camera, finish the file (idempotent); raises what went wrong writing."""
        self.camera.close()
        self._thread.join(10.0)
        self._writer.release()
        if self.error is not None:
            raise UsageError(f"writing {self.path} failed: {self.error}")

    def write_truth(self, path: Path, t_dev_shift_s: float = 0.0) -> None:
        """The per-frame truth as CSV, device times shifted by ``t_dev_shift_s``."""
        try:
            with path.open("w", newline="", encoding="ascii") as f:
                w = csv.writer(f)
                w.writerow(TRUTH_COLUMNS)
                for r in self.rows:
                    w.writerow(
                        (
                            r.frame,
                            f"{r.t_cam_s:.6f}",
                            f"{r.t_dev_s + t_dev_shift_s:.6f}",
                            f"{r.x_m:.7g}",
                            f"{r.y_m:.7g}",
                            f"{r.theta_rad:.7g}",
                            f"{r.phi0_rad:.7g}",
                            f"{r.phi1_rad:.7g}",
                            f"{r.led:.4f}",
                            int(r.dropped),
                        )
                    )
        except OSError as exc:
            raise UsageError(f"cannot write {path}: {exc.strerror or exc}") from None
