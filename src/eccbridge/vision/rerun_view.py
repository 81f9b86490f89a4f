"""The camera in a Rerun recording: its frames with the markers found drawn over them, the
tracked pose beside the rig's drawing, and (in simulation) the true pose next to it.

Entities (all on the recordings' ``time`` timeline: device time once the video is synced, else
the video's own time):

* ``camera/image``: the frames, JPEG-compressed, every ``image_every``-th (a recording of every
  frame at full quality would be hundreds of MB); ``camera/image/markers``: each marker's outline
  and id; ``camera/image/led``: the sync LED's region, green when lit.
* ``rig/tracked``: the case outline and trail where the camera puts it, in the same top view as
  the recordings' ``rig/body`` (ground truth or nothing); ``rig/true``: the true outline when a
  simulation's truth is given without a run.
* ``vision/pose/...`` (x, y, heading as tracked), ``vision/true/...`` and
  ``vision/error/...`` (position error in mm, heading error in degrees) in simulation,
  ``vision/residual`` (reprojection error, px) and ``vision/latency`` (live: frame to pose, ms).

The logger only formats and sends; it is called from the tracking loop's thread, never from the
rig's reader.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
import rerun as rr
import rerun.blueprint as rrb

from eccbridge.recording import blueprint as bp
from eccbridge.recording import rig_drawing as rd
from eccbridge.vision.tracker import Observation

FloatArray = npt.NDArray[np.float64]
TIMELINE = "time"
CAMERA = "camera"
TRACKED = "rig/tracked"
TRUE = "rig/true"
FLUSH_EVERY = 30
"""Observations gathered before their series are sent as columns."""
_FLIP = np.array([1.0, -1.0])
COLOURS = {
    "tracked": (255, 140, 0),
    "true": (120, 200, 255),
    "marker": (0, 255, 0),
    "case": (255, 60, 60),
    "led_on": (60, 255, 60),
    "led_off": (120, 120, 120),
}


def camera_blueprint() -> rrb.Blueprint:
    """The recordings' layout with the camera's frames and the tracking's series added."""
    return bp.default_blueprint(
        extra_left=(
            rrb.Spatial2DView(origin=CAMERA, name="camera (markers found)"),
            rrb.TimeSeriesView(origin="vision", name="tracked pose, error, latency"),
        )
    )


class CameraLogger:
    """Sends frames, markers and poses of a tracked video or live camera to ``rec``."""

    def __init__(
        self,
        rec: rr.RecordingStream,
        *,
        led: tuple[float, float, float] | None = None,
        image_every: int = 4,
        jpeg_quality: int = 70,
    ) -> None:
        self.rec = rec
        self.led = led
        self.image_every = max(1, image_every)
        self.jpeg_quality = jpeg_quality
        self._trail = rd.Trail()
        self._true_trail = rd.Trail()
        self._rows: list[tuple[float, float, float, float, float]] = []
        self._truth: list[tuple[float, float, float, float, float, float, float]] = []
        self._latency: list[tuple[float, float]] = []
        self._frames = 0
        self._styled = False

    def _style(self) -> None:
        if self._styled:
            return
        self._styled = True
        log = self.rec.log
        log("vision/pose", rr.SeriesLines(names=["x (m)", "y (m)", "heading (rad)"]), static=True)
        log("vision/true", rr.SeriesLines(names=["x (m)", "y (m)", "heading (rad)"]), static=True)
        log("vision/error", rr.SeriesLines(names=["position (mm)", "heading (deg)"]), static=True)
        log("vision/residual", rr.SeriesLines(names=["reprojection (px)"]), static=True)
        log("vision/latency", rr.SeriesLines(names=["frame to pose (ms)"]), static=True)

    def log(
        self,
        t_s: float,
        obs: Observation,
        image: npt.NDArray[np.uint8] | None = None,
        truth: tuple[float, float, float] | None = None,
    ) -> None:
        """One frame's observation at time ``t_s`` (its picture when given, every n-th one),
        with the true pose ``(x, y, theta)`` when the simulation knows it."""
        self._style()
        rec = self.rec
        self._frames += 1
        if image is not None and (self._frames - 1) % self.image_every == 0:
            rec.set_time(TIMELINE, duration=t_s)
            rec.log(f"{CAMERA}/image", rr.Image(image).compress(jpeg_quality=self.jpeg_quality))
            quads = [np.vstack((q, q[:1])) for q in obs.corners.values()]
            rec.log(
                f"{CAMERA}/image/markers",
                rr.LineStrips2D(
                    quads, colors=COLOURS["marker"], labels=[str(i) for i in obs.corners]
                ),
            )
            if self.led is not None:
                x, y, r = self.led
                lit = math.isfinite(obs.led) and obs.led > 128
                rec.log(
                    f"{CAMERA}/image/led",
                    rr.Boxes2D(
                        centers=[(x, y)],
                        half_sizes=[(r + 2, r + 2)],
                        colors=COLOURS["led_on" if lit else "led_off"],
                    ),
                )
            if obs.found:
                rec.log(
                    TRACKED,
                    self._outline(obs.x_m, obs.y_m, obs.theta_rad, self._trail, COLOURS["tracked"]),
                )
            if truth is not None and all(math.isfinite(v) for v in truth):
                rec.log(TRUE, self._outline(*truth, self._true_trail, COLOURS["true"]))
        self._rows.append((t_s, obs.x_m, obs.y_m, obs.theta_rad, obs.residual_px))
        if truth is not None:
            self._truth.append((t_s, *truth, obs.x_m, obs.y_m, obs.theta_rad))
        if len(self._rows) >= FLUSH_EVERY:
            self.flush()

    @staticmethod
    def _outline(
        x: float, y: float, theta: float, trail: rd.Trail, colour: tuple[int, ...]
    ) -> rr.LineStrips2D:
        frame = rd.draw(rd.Pose2D(x, y, theta), (None, None))
        trail.add(x, y)
        strips = [frame.case * _FLIP]
        if len(trail.points) > 1:
            strips.append(trail.array() * _FLIP)
        return rr.LineStrips2D(strips, colors=colour, radii=0.0008)

    def log_latency(self, t_s: float, latency_s: float) -> None:
        """A live frame's frame-to-pose latency."""
        self._latency.append((t_s, latency_s * 1e3))

    def _send(self, entity: str, rows: Sequence[Sequence[float]], cols: slice) -> None:
        a = np.array(rows, dtype=np.float64)
        self.rec.send_columns(
            entity,
            indexes=[rr.TimeColumn(TIMELINE, duration=a[:, 0])],
            columns=rr.Scalars.columns(scalars=a[:, cols]),
        )

    def flush(self) -> None:
        """Send the gathered series."""
        if self._rows:
            self._send("vision/pose", self._rows, slice(1, 4))
            self._send("vision/residual", self._rows, slice(4, 5))
            self._rows = []
        if self._truth:
            a = np.array(self._truth)
            err = np.column_stack(
                (
                    a[:, 0],
                    np.hypot(a[:, 4] - a[:, 1], a[:, 5] - a[:, 2]) * 1e3,
                    np.degrees(a[:, 6] - a[:, 3]),
                )
            )
            self._send("vision/true", self._truth, slice(1, 4))
            self._send("vision/error", err.tolist(), slice(1, 3))
            self._truth = []
        if self._latency:
            self._send("vision/latency", self._latency, slice(1, 2))
            self._latency = []
