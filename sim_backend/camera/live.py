"""The simulated camera as a live frame source, tied to a simulated device tick by tick.

:class:`CameraTap` sits in front of a device core (the virtual device or the firmware in simavr:
anything with ``tick_s``, ``feed``, ``step``, ``drain``, a ``body`` whose ``truth()`` is the
ground truth, and ``ticks``) and hands the body's true state after every tick to a
:class:`LiveCamera`. The harness knows the body's pose even where the firmware does not, so the
camera films the firmware's rig exactly as the virtual one's.

The camera keeps the last few states, and when a frame's exposure has closed (plus the camera's
``latency_s``) it queues the frame's states and the LED's lit fraction; :meth:`LiveCamera.read`,
on the consumer's thread, renders the frame and returns it. So rendering never runs on the
device's thread, and the consumer decides how fast frames are made:

* **lockstep** (``sim://?lockstep=1``, device time passes only while the host reads): once a
  consumer reads, the device waits at each frame until the consumer has taken it and come back
  for the next; the camera never misses a frame and a run depends on nothing but its inputs.
  A consumer that stays away longer than ``max_wait_s`` of wall time is given up on (frames
  then queue and the oldest are dropped), so a wedged consumer can never wedge the device.
* **real time**: the device never waits; a consumer that falls behind loses the oldest frames
  (counted in :attr:`LiveCamera.overruns`), as a real camera's driver would.
"""

from __future__ import annotations

import collections
import logging
import math
import random
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from eccbridge.errors import UsageError

from .led import LedRecorder, LedSchedule, LedSource
from .optics import CameraSpec
from .render import BodyState, Renderer, interpolate
from .scene import Scene

log = logging.getLogger(__name__)

HISTORY_S = 0.2
"""How much of the body's past the camera keeps (longer than any exposure and latency)."""
QUEUE_FRAMES = 4
"""Frames waiting for a consumer before the oldest is dropped."""
STATE_MARGIN_S = 0.002
"""States kept beyond an exposure's ends (interpolation needs one tick on each side)."""


@dataclass(frozen=True, slots=True)
class CameraFrame:
    """One picture: its index and time on the camera's clock, and (simulation only) the truth.

    ``t_s`` is the middle of the exposure on the camera's own clock; ``t_dev_s`` the same instant
    on the device's clock; ``truth`` the body then; ``led`` the LED's lit fraction of the
    exposure.
    """

    index: int
    t_s: float
    image: npt.NDArray[np.uint8]
    t_dev_s: float
    truth: BodyState
    led: float


@dataclass(frozen=True, slots=True)
class _Job:
    index: int
    t0_s: float
    t1_s: float
    states: tuple[BodyState, ...]
    led: float


class TruthLike(Protocol):
    """The ground-truth fields the camera reads (``sim_backend.device.body.Truth`` has them)."""

    @property
    def x_m(self) -> float: ...
    @property
    def y_m(self) -> float: ...
    @property
    def theta_rad(self) -> float: ...
    @property
    def phi0_rad(self) -> float: ...
    @property
    def phi1_rad(self) -> float: ...


class LiveCamera:
    """Frames of the simulated rig as its device runs (see the module notes).

    ``led``: the LED's pattern on the device's clock (a schedule, or None to follow the pin the
    tap reports; with neither the LED stays dark). ``start_index``: the first frame to make;
    None starts with the first frame exposed after the first tick, 0 also makes the frames the
    camera took before (a camera started earlier than the device: they show the first state).
    """

    def __init__(
        self,
        spec: CameraSpec | None = None,
        scene: Scene | None = None,
        *,
        led: LedSource | None = None,
        lockstep: bool = True,
        start_index: int | None = None,
        max_wait_s: float = 10.0,
    ) -> None:
        self.spec = spec or CameraSpec()
        self.scene = scene or Scene()
        self.led: LedSource = led if led is not None else LedRecorder()
        self.lockstep = lockstep
        self.max_wait_s = max_wait_s
        self.renderer = Renderer(self.spec, self.scene)
        """Built now, on the caller's thread: its textures and floor take a moment, which a
        lockstep device must not spend waiting for the first frame."""
        self._history: collections.deque[BodyState] = collections.deque()
        self._next: int | None = start_index
        self._queue: collections.deque[_Job] = collections.deque()
        self._cv = threading.Condition()
        self._closed = False
        self._consumer_seen = False
        self._consumer_waiting = False
        self._consumer_gone = False
        self._drops = random.Random(self.spec.seed + 31)
        self._noise = np.random.default_rng(self.spec.seed + 37)
        self.frames = 0
        self.dropped = 0
        """Frames the simulated camera lost on purpose (``drop_rate``)."""
        self.overruns = 0
        """Frames lost because no consumer took them in time."""

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` in pixels."""
        return self.spec.size

    @property
    def fps(self) -> float:
        """Frames per second on the camera's clock."""
        return self.spec.fps

    # ------------------------------------------------------------------ device side

    def on_tick(
        self,
        t_s: float,
        truth: Callable[[], TruthLike],
        led_on: bool | None = None,
        led_since_s: float | None = None,
    ) -> None:
        """A tick ended at device time ``t_s``; ``truth()`` gives the body's true state then,
        ``led_on`` the sync LED's level since ``led_since_s`` (the tick's start).

        The truth is read only for ticks within a frame's exposure (it costs a little for
        every one of the device's thousand ticks a second).
        """
        if self._closed:
            return
        if led_on is not None and isinstance(self.led, LedRecorder):
            self.led.record(t_s if led_since_s is None else led_since_s, led_on)
        spec = self.spec
        if self._next is None:
            self._next = max(0, math.ceil((spec.camera_time(t_s) + spec.exposure_s / 2) * spec.fps))
        t0, t1 = spec.exposure(self._next)
        hist = self._history
        if t_s >= t0 - STATE_MARGIN_S or not hist:
            g = truth()
            state = BodyState(t_s, g.x_m, g.y_m, g.theta_rad, g.phi0_rad, g.phi1_rad)
            if all(math.isfinite(v) for v in (state.x_m, state.y_m, state.theta_rad)):
                hist.append(state)
                while hist[0].t_s < t_s - HISTORY_S:
                    hist.popleft()
        if not hist:
            return
        while True:
            t0, t1 = spec.exposure(self._next)
            if t1 + spec.latency_s > t_s:
                break
            index = self._next
            self._next += 1
            if self._drops.random() < spec.drop_rate:
                self.dropped += 1
                continue
            states = tuple(
                s for s in hist if t0 - STATE_MARGIN_S <= s.t_s <= t1 + STATE_MARGIN_S
            ) or (hist[0] if t1 < hist[0].t_s else hist[-1],)
            self._push(_Job(index, t0, t1, states, self.led.on_fraction(t0, t1)))

    def _push(self, job: _Job) -> None:
        with self._cv:
            if len(self._queue) >= QUEUE_FRAMES:
                self._queue.popleft()
                self.overruns += 1
            self._queue.append(job)
            self._cv.notify_all()
            if not (self.lockstep and self._consumer_seen) or self._consumer_gone:
                return
            deadline = time.monotonic() + self.max_wait_s
            while not self._closed and (self._queue or not self._consumer_waiting):
                left = deadline - time.monotonic()
                if left <= 0:
                    self._consumer_gone = True
                    log.warning("simulated camera: the consumer stopped reading; frames queue")
                    return
                self._cv.wait(left)

    # ------------------------------------------------------------------ consumer side

    def read(self, timeout_s: float | None = None) -> CameraFrame | None:
        """The next frame, rendered now; None when closed (or nothing came within
        ``timeout_s`` seconds of wall time)."""
        with self._cv:
            self._consumer_seen = True
            self._consumer_gone = False
            self._consumer_waiting = True
            self._cv.notify_all()
            try:
                ok = self._cv.wait_for(lambda: self._queue or self._closed, timeout_s)
                if not ok or not self._queue:
                    return None
                job = self._queue.popleft()
            finally:
                self._consumer_waiting = False
            self._cv.notify_all()
        mid = 0.5 * (job.t0_s + job.t1_s)
        image = self.renderer.render(
            job.states, job.led, t0_s=job.t0_s, t1_s=job.t1_s, rng=self._noise
        )
        self.frames += 1
        return CameraFrame(
            job.index, job.index / self.spec.fps, image, mid, interpolate(job.states, mid), job.led
        )

    def close(self) -> None:
        """Stop making frames; a blocked :meth:`read` returns None, a waiting device goes on."""
        with self._cv:
            self._closed = True
            self._cv.notify_all()


class DeviceLike(Protocol):
    """What the tap needs from a device core beyond the link's interface."""

    @property
    def tick_s(self) -> float: ...

    ticks: int

    def feed(self, data: bytes) -> None: ...

    def step(self) -> None: ...

    def drain(self) -> bytes: ...


def device_sync_led(device: object) -> bool | None:
    """The device's sync LED pin (``sync_led``, docs/protocol.md 3.1), None if it has none."""
    level = getattr(device, "sync_led", None)
    return None if level is None else bool(level)


class CameraTap:
    """A device core that runs ``inner`` and shows the camera each tick's true state.

    Everything else (``body``, ``model_error``, ``encoder``...) is the inner device's, so code
    that looks behind a port sees the device as before. ``led_of(device)`` reads the device's
    sync LED pin after a tick, its level since the tick's start (None: the device has no such
    pin, and the camera follows the schedule it was given).
    """

    def __init__(
        self,
        inner: DeviceLike,
        camera: LiveCamera,
        led_of: Callable[[Any], bool | None] = device_sync_led,
    ) -> None:
        self.inner = inner
        self.camera = camera
        self.led_of = led_of

    @property
    def tick_s(self) -> float:
        """The inner device's tick."""
        return self.inner.tick_s

    def feed(self, data: bytes) -> None:
        """Bytes for the inner device."""
        self.inner.feed(data)

    def step(self) -> None:
        """One tick of the inner device, then its state to the camera."""
        inner = self.inner
        started = inner.ticks * inner.tick_s
        inner.step()
        body = getattr(inner, "body", None)
        if body is not None:
            led = self.led_of(inner)
            self.camera.on_tick(inner.ticks * inner.tick_s, body.truth, led, started)

    def drain(self) -> bytes:
        """The inner device's output."""
        return self.inner.drain()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def attach(
    port: object,
    spec: CameraSpec | None = None,
    scene: Scene | None = None,
    *,
    led: LedSchedule | None = None,
    start_index: int | None = None,
) -> LiveCamera:
    """Put a simulated camera on the device behind an open in-process ``sim://`` port.

    Raises :class:`~eccbridge.errors.UsageError` for any other port (a real board, a
    pseudo-terminal or TCP simulator, whose body lives in another process).
    """
    link = getattr(port, "link", None)
    device = getattr(link, "device", None)
    if device is None or getattr(device, "body", None) is None:
        raise UsageError(
            "camera:sim films the simulated rig of an in-process sim:// port "
            "(e.g. --port 'sim://?lockstep=1'); this port has none"
        )
    clock = getattr(port, "device_clock", None)
    lockstep = bool(getattr(clock, "lockstep", False))
    camera = LiveCamera(spec, scene, led=led, lockstep=lockstep, start_index=start_index)
    link.device = CameraTap(device, camera)  # type: ignore[union-attr]
    return camera
