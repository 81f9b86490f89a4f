"""From one frame to the body's pose: markers found, corners refined, a rigid fit on the plane.

Per frame (:meth:`Tracker.track`):

1. **Find the markers** with ArUco, in a box around where the case was in the last frame (a
   quarter of the picture or less: detection costs in proportion to the pixels searched), over
   the whole picture when that box does not show at least two case markers.
2. **Refine their corners** from their edges (:mod:`eccbridge.vision.edges`, unbiased to a
   few hundredths of a pixel where ArUco's own refinement is a quarter pixel off).
3. **Fit the case's pose**: every corner of every case marker seen, mapped to the plane by the
   calibration, against the same corner in the case frame (the layout), a least-squares rigid
   fit (position of the feet's centre and heading); a marker that does not fit (a misread id)
   is dropped and the fit repeated. The reprojection error is the RMS distance in pixels
   between the detected corners and the fitted pose's.
4. **The eccentrics' angles** from their disc markers (relative to the case, unwrapped from
   frame to frame), when seen.
5. **The sync LED's brightness**: the mean grey level of its region.

A frame identical to the one before (a dropped frame a recorder filled in) is reported as a
duplicate, never as a measurement of the new instant. A frame without the case is lost: its
pose is NaN, never interpolated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
import numpy.typing as npt

from eccbridge.vision.calibration import Calibration
from eccbridge.vision.edges import refine_corners

FloatArray = npt.NDArray[np.float64]
U8Array = npt.NDArray[np.uint8]

ROI_MARGIN_PX = 40
"""Pixels around the case's last box searched first (the body moves < 10 px a frame)."""
OUTLIER_PX = 3.0
"""A case marker whose corners miss the fitted pose by more than this is dropped."""


class MarkerDetector:
    """ArUco tuned for the rig: one threshold window sized to the markers' bit cells, small
    contours skipped, corners refined from the markers' edges."""

    def __init__(
        self, dictionary: str, *, cell_px: float | None = None, min_side_px: float | None = None
    ) -> None:
        self.dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
        self.params = cv2.aruco.DetectorParameters()
        self.params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE
        if cell_px is not None:
            win = max(7, 2 * round(cell_px) + 3) | 1
            self.params.adaptiveThreshWinSizeMin = win
            self.params.adaptiveThreshWinSizeMax = win
        self.min_side_px = min_side_px
        self._detector = cv2.aruco.ArucoDetector(self.dictionary, self.params)
        self._rate = self.params.minMarkerPerimeterRate

    def detect(
        self, image: U8Array, box: tuple[int, int, int, int] | None = None
    ) -> dict[int, FloatArray]:
        """Each marker seen (in ``box`` ``(x0, y0, x1, y1)`` if given): id -> its four corners
        ``(4, 2)`` in the picture's pixels."""
        x0 = y0 = 0
        view = image
        if box is not None:
            x0, y0, x1, y1 = box
            view = image[y0:y1, x0:x1]
        if self.min_side_px is not None:
            rate = max(0.01, min(0.5, 4 * self.min_side_px * 0.6 / max(view.shape)))
            if abs(rate - self._rate) > 1e-3:
                self.params.minMarkerPerimeterRate = rate
                self._detector.setDetectorParameters(self.params)
                self._rate = rate
        corners, ids, _ = self._detector.detectMarkers(view)
        if ids is None or len(ids) == 0:
            return {}
        quads = np.array(corners, dtype=np.float64).reshape(-1, 4, 2)
        quads = refine_corners(view, quads) + np.array([x0, y0], dtype=np.float64)
        out: dict[int, FloatArray] = {}
        for i, q in zip(ids.ravel().tolist(), quads, strict=True):
            out.setdefault(int(i), q)  # a second marker with the same id is ignored
        return out


@dataclass(frozen=True, slots=True)
class Observation:
    """What one frame showed. Angles in radians, positions in metres on the plane."""

    index: int
    t_s: float
    found: bool
    x_m: float = math.nan
    y_m: float = math.nan
    theta_rad: float = math.nan
    phi0_rad: float = math.nan
    phi1_rad: float = math.nan
    residual_px: float = math.nan
    ids: tuple[int, ...] = ()
    led: float = math.nan
    duplicate: bool = False
    corners: dict[int, FloatArray] = field(default_factory=dict, repr=False, compare=False)

    @property
    def phis(self) -> tuple[float, float]:
        """Both eccentrics' optical angles (NaN where not seen)."""
        return self.phi0_rad, self.phi1_rad


def rigid_fit(local: FloatArray, plane: FloatArray) -> tuple[float, float, float]:
    """``(x, y, theta)`` of the rotation and shift best mapping ``local`` onto ``plane``."""
    ml, mp = local.mean(axis=0), plane.mean(axis=0)
    a, b = local - ml, plane - mp
    theta = math.atan2(float((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum()), float((a * b).sum()))
    c, s = math.cos(theta), math.sin(theta)
    x = mp[0] - (c * ml[0] - s * ml[1])
    y = mp[1] - (s * ml[0] + c * ml[1])
    return float(x), float(y), theta


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


class Tracker:
    """The body's pose, frame after frame, with one calibration (see the module notes)."""

    def __init__(self, calib: Calibration, *, use_roi: bool = True) -> None:
        self.calib = calib
        layout = calib.layout
        px_per_m = calib.px_per_m
        self.detector = MarkerDetector(
            layout.dictionary,
            cell_px=layout.smallest_side_m / 6 * px_per_m,
            min_side_px=layout.smallest_side_m * px_per_m,
        )
        self.use_roi = use_roi
        self._case = {m.id: m.corners() for m in layout.case}
        self._discs = layout.disc_ids
        self._extent_m = layout.case_extent_m()
        self._last: Observation | None = None
        self._last_image: U8Array | None = None
        self._phi: list[float | None] = [None, None]
        self._led_mask: tuple[tuple[int, int, int, int], npt.NDArray[np.bool_]] | None = None
        if calib.led is not None:
            self._led_mask = self._led_region()

    def _led_region(self) -> tuple[tuple[int, int, int, int], npt.NDArray[np.bool_]]:
        led = self.calib.led
        assert led is not None
        r = max(1.0, led.radius_px)
        x0, y0 = max(0, int(led.x_px - r)), max(0, int(led.y_px - r))
        x1 = min(self.calib.width_px, int(led.x_px + r) + 2)
        y1 = min(self.calib.height_px, int(led.y_px + r) + 2)
        yy, xx = np.mgrid[y0:y1, x0:x1]
        mask = (xx - led.x_px) ** 2 + (yy - led.y_px) ** 2 <= r * r
        if not mask.any():
            mask[...] = True
        return (x0, y0, x1, y1), mask

    def led_level(self, gray: U8Array) -> float:
        """Mean grey level in the LED's region (NaN without one)."""
        if self._led_mask is None:
            return math.nan
        (x0, y0, x1, y1), mask = self._led_mask
        return float(gray[y0:y1, x0:x1][mask].mean())

    def _search_box(self) -> tuple[int, int, int, int] | None:
        last = self._last
        if not self.use_roi or last is None or not last.found:
            return None
        r = self._extent_m
        c, s = math.cos(last.theta_rad), math.sin(last.theta_rad)
        corners = np.array(
            [
                (last.x_m + c * dx - s * dy, last.y_m + s * dx + c * dy)
                for dx, dy in ((-r, -r), (r, -r), (r, r), (-r, r))
            ]
        )
        px = self.calib.to_pixels(corners)
        w, h = self.calib.width_px, self.calib.height_px
        x0 = max(0, int(px[:, 0].min()) - ROI_MARGIN_PX)
        y0 = max(0, int(px[:, 1].min()) - ROI_MARGIN_PX)
        x1 = min(w, int(px[:, 0].max()) + ROI_MARGIN_PX)
        y1 = min(h, int(px[:, 1].max()) + ROI_MARGIN_PX)
        return (x0, y0, x1, y1) if x1 - x0 > 16 and y1 - y0 > 16 else None

    def track(self, image: npt.NDArray[np.uint8], index: int, t_s: float) -> Observation:
        """The observation of one frame (grey or BGR)."""
        gray: U8Array = np.asarray(
            image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), dtype=np.uint8
        )
        led = self.led_level(gray)
        prev = self._last_image
        self._last_image = gray
        if (
            prev is not None
            and prev.shape == gray.shape
            and np.array_equal(prev[::16, ::16], gray[::16, ::16])
            and np.array_equal(prev, gray)
        ):
            return Observation(index, t_s, False, led=led, duplicate=True)
        box = self._search_box()
        found = self.detector.detect(gray, box)
        if box is not None and sum(i in self._case for i in found) < 2:
            found = self.detector.detect(gray)
        obs = self._pose(found, index, t_s, led)
        self._last = obs
        return obs

    def _pose(
        self, found: dict[int, FloatArray], index: int, t_s: float, led: float
    ) -> Observation:
        ids = tuple(sorted(found))
        case = [i for i in ids if i in self._case]
        if not case:
            return Observation(index, t_s, False, ids=ids, led=led, corners=found)
        # every corner seen, mapped to the plane in one go (the small numpy calls add up)
        seen = [i for i in ids if i in self._case or i in self._discs]
        on_plane = self.calib.to_plane(np.concatenate([found[i] for i in seen])).reshape(-1, 4, 2)
        plane = dict(zip(seen, on_plane, strict=True))
        while True:
            local = np.concatenate([self._case[i] for i in case])
            x, y, th = rigid_fit(local, np.concatenate([plane[i] for i in case]))
            c, s = math.cos(th), math.sin(th)
            fitted = self.calib.to_pixels(local @ np.array([[c, s], [-s, c]]) + (x, y))
            err = (fitted.reshape(-1, 4, 2) - np.stack([found[i] for i in case])).reshape(-1, 8)
            miss = np.abs(err).max(axis=1)
            worst = int(np.argmax(miss))
            if len(case) == 1 or miss[worst] <= OUTLIER_PX:
                break
            del case[worst]
        residual = float(np.sqrt((err**2).sum() / (4 * len(case))))
        last = self._last
        if last is not None and last.found:
            th = last.theta_rad + _wrap(th - last.theta_rad)  # a heading that keeps turning
        phis = [math.nan, math.nan]
        for i in ids:
            disc = self._discs.get(i)
            if disc is None:
                continue
            q = plane[i]
            # the marker's own x axis on the plane: along its top and bottom edges
            v = (q[1] - q[0]) + (q[2] - q[3])
            angle = _wrap(math.atan2(float(v[1]), float(v[0])) - th)
            prev = self._phi[disc.wheel]
            if prev is not None:
                angle = prev + _wrap(angle - prev)
            self._phi[disc.wheel] = angle
            phis[disc.wheel] = angle
        return Observation(
            index, t_s, True, x, y, th, phis[0], phis[1], residual, ids, led, corners=found
        )
