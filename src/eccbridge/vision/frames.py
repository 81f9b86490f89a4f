"""Frame sources: a video file, a live camera, or anything else that hands out frames.

The interface is structural (:class:`FrameSource`, :class:`Frame`), so the simulated camera
(``sim_backend.camera``), which the host never imports, serves frames to the same code as a
file or a webcam. A frame carries its index and its time on the source's clock: the container's
time for a file, the driver's (or the host's, at arrival) for a live camera, the simulated
camera's own for the simulation.

:class:`VideoFile` reads a file with ``cv2.VideoCapture`` and tells a video that breaks before
its end (fewer frames than its header promises, or a frame that cannot be decoded) from one that
ends: :attr:`VideoFile.broken` says so after the last frame, so a caller keeps every frame up to
the break and then reports it. :class:`CameraFrames` opens a camera by index or path.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from eccbridge.vision.errors import CameraOpenError, VideoError
from eccbridge.vision.opencv import quiet_opencv

U8Array = npt.NDArray[np.uint8]


class Frame(Protocol):
    """One picture and where it sits in time."""

    @property
    def index(self) -> int: ...
    @property
    def t_s(self) -> float: ...
    @property
    def image(self) -> npt.NDArray[np.uint8]: ...


class FrameSource(Protocol):
    """Anything that hands out frames until it has no more (``read`` returns None)."""

    @property
    def size(self) -> tuple[int, int]: ...
    @property
    def fps(self) -> float: ...

    def read(self, timeout_s: float | None = None) -> Frame | None: ...

    def close(self) -> None: ...


@dataclass(frozen=True, slots=True)
class VideoFrame:
    """A frame read from a file or a camera (grey)."""

    index: int
    t_s: float
    image: U8Array


def _grey(image: object) -> U8Array:
    """A grey 8-bit picture of what a capture returned (grey or BGR)."""
    import cv2

    a = np.asarray(image, dtype=np.uint8)
    if a.ndim == 2:
        return a
    return np.asarray(cv2.cvtColor(a, cv2.COLOR_BGR2GRAY), dtype=np.uint8)


class _Capture:
    """What a file and a camera share: an OpenCV capture, its picture size and rate."""

    _cap: Any
    _size: tuple[int, int]
    _fps: float

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)``."""
        return self._size

    @property
    def fps(self) -> float:
        """Frames per second, as the container or the driver states it."""
        return self._fps

    def close(self) -> None:
        """Release the file or the camera."""
        self._cap.release()


class VideoFile(_Capture):
    """A video file as a frame source (see the module notes)."""

    def __init__(self, path: Path) -> None:
        import cv2

        quiet_opencv()
        self.path = path
        if not path.is_file():
            raise VideoError(f"{path}: no such video file")
        self._cap = cv2.VideoCapture(str(path))
        if not self._cap.isOpened():
            raise VideoError(f"{path}: not a video this OpenCV can read")
        w = int(self._cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        h = int(self._cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        fps = float(self._cap.get(cv2.CAP_PROP_FPS))
        if w <= 0 or h <= 0:
            raise VideoError(f"{path}: the video has no picture size")
        self._size = (w, h)
        self._fps = fps if math.isfinite(fps) and fps > 0 else 30.0
        count = self._cap.get(cv2.CAP_PROP_FRAME_COUNT)
        self.frame_count = int(count) if math.isfinite(count) and count > 0 else None
        """Frames the container promises (None if it does not say)."""
        self.frames_read = 0
        self.broken: str | None = None
        """Why the video ended early (None while it reads, or when it ended as promised)."""
        self._last_t = -math.inf
        self._ended = False
        self._cap.set(cv2.CAP_PROP_CONVERT_RGB, 0)  # the decoder's own luma: no colour round trip
        self._first: tuple[bool, object] | None = self._cap.read()
        if self._first[0] and np.asarray(self._first[1]).shape != (h, w):
            # a pixel format whose raw frames are not plain grey: decode to colour after all
            self._cap.release()
            self._cap = cv2.VideoCapture(str(path))
            self._first = self._cap.read()

    def read(self, timeout_s: float | None = None) -> VideoFrame | None:
        """The next frame, or None at the end (then see :attr:`broken`)."""
        import cv2

        if self._ended:
            return None
        try:
            if self._first is not None:
                (ok, image), self._first = self._first, None
            else:
                ok, image = self._cap.read()
        except cv2.error as exc:
            ok, image = False, None
            self.broken = f"frame {self.frames_read} cannot be decoded ({exc})"
        if not ok or image is None or np.asarray(image).shape[1::-1][-2:] != self._size:
            self._ended = True
            count = self.frame_count
            if self.broken is None and count is not None and self.frames_read < count - 1:
                self.broken = (
                    f"the video breaks after frame {self.frames_read} of the "
                    f"{self.frame_count} its header announces"
                )
            if self.frames_read == 0 and self.broken is None:
                self.broken = "no frame can be decoded"
            return None
        t = self._cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
        index = self.frames_read
        if not (math.isfinite(t) and t > self._last_t):
            t = index / self._fps  # a container without usable times: the nominal rate
        self._last_t = t
        self.frames_read += 1
        return VideoFrame(index, t, _grey(image))


def parse_camera(spec: str) -> int | str:
    """A camera index (``"0"``) or a device path / URL that ``cv2.VideoCapture`` opens."""
    text = spec.strip()
    if text.isdigit():
        return int(text)
    if not text:
        raise CameraOpenError("an empty camera name; use an index (0) or a device path")
    return text


class CameraFrames(_Capture):
    """A live camera (V4L2 device by index or path, or any URL ``cv2.VideoCapture`` opens).

    Frames are stamped on the host's monotonic clock when they arrive (``t_s``), less the
    driver's buffer: the time a frame was taken is not known better than that on a webcam, and
    the sync LED (docs/tracking.md) measures what is left.
    """

    def __init__(
        self,
        spec: str,
        *,
        size: tuple[int, int] | None = None,
        fps: float | None = None,
        open_timeout_s: float = 5.0,
    ) -> None:
        import cv2

        quiet_opencv()
        self.name = spec
        target = parse_camera(spec)
        self._cap = cv2.VideoCapture(target)
        if not self._cap.isOpened():
            raise CameraOpenError(f"camera {spec!r} does not open (is it connected, and yours?)")
        if size is not None:
            self._cap.set(cv2.CAP_PROP_FRAME_WIDTH, size[0])
            self._cap.set(cv2.CAP_PROP_FRAME_HEIGHT, size[1])
        if fps is not None:
            self._cap.set(cv2.CAP_PROP_FPS, fps)
        start = time.monotonic()
        ok, image = self._cap.read()
        while not ok and time.monotonic() - start < open_timeout_s:
            time.sleep(0.05)
            ok, image = self._cap.read()
        if not ok or image is None:
            self._cap.release()
            raise CameraOpenError(f"camera {spec!r} opens but gives no picture")
        self._first: U8Array | None = _grey(image)
        h, w = self._first.shape
        self._size = (w, h)
        rate = float(self._cap.get(cv2.CAP_PROP_FPS))
        self._fps = rate if math.isfinite(rate) and rate > 0 else 30.0
        self._index = 0
        self._t0 = time.monotonic()

    def read(self, timeout_s: float | None = None) -> VideoFrame | None:
        """The next frame as it arrives; None once the camera stops giving pictures."""
        if self._first is not None:
            image, self._first = self._first, None
        else:
            ok, raw = self._cap.read()
            if not ok or raw is None:
                return None
            image = _grey(raw)
        frame = VideoFrame(self._index, time.monotonic() - self._t0, image)
        self._index += 1
        return frame
