"""The simulated camera's picture of the rig: a pure function of the ground truth.

:meth:`Renderer.render` takes the body's states over one exposure and the LED's lit fraction and
returns a grey 8-bit frame. How, and why so:

* **Ideal picture first, sensor last.** The textured floor is warped into the ideal (pinhole)
  picture once; each frame copies it, draws the body into its bounding box only, adds the LED,
  then applies the lens distortion (one ``remap`` of the whole frame, when there is any) and the
  sensor's noise. Drawing only the body's box is what keeps rendering several times faster than
  real time (notes/vision.md: a full-frame ``warpPerspective`` is the slow half).
* **Sub-pixel honest markers.** A marker is a texture at about twice the pixels it covers,
  slightly blurred, warped with its exact homography (case pose, marker place, camera), so its
  edges fall where the geometry puts them, to a small fraction of a pixel; polygons and circles
  are drawn anti-aliased with fixed-point coordinates.
* **Motion blur from the exposure.** When the body or a disc moves more than a quarter pixel
  during the exposure, the body is drawn at several instants across it and averaged, as the
  sensor integrates.
* **Noise from a pool.** Gaussian noise for a whole frame costs more than the rest of the frame;
  a few pre-drawn noise fields, read at a random offset each frame, are as good for a tracker.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from .optics import CameraSpec, FloatArray
from .scene import Marker, Scene

U8Array = npt.NDArray[np.uint8]
NOISE_POOL = 6
NOISE_PAD = 32
BLUR_STEP_PX = 1.0
"""At most this many pixels of motion between two instants drawn within one exposure."""
MAX_BLUR_STEPS = 12


@dataclass(frozen=True, slots=True)
class BodyState:
    """The body and its wheels at one device time (world frame, radians)."""

    t_s: float
    x_m: float
    y_m: float
    theta_rad: float
    phi0_rad: float
    phi1_rad: float

    def pose_matrix(self) -> FloatArray:
        """Case frame to world plane, as a 3x3 homogeneous matrix."""
        c, s = math.cos(self.theta_rad), math.sin(self.theta_rad)
        return np.array([[c, -s, self.x_m], [s, c, self.y_m], [0.0, 0.0, 1.0]])

    def phi(self, wheel: int) -> float:
        """Wheel ``wheel``'s angle."""
        return self.phi0_rad if wheel == 0 else self.phi1_rad


def interpolate(states: Sequence[BodyState], t_s: float) -> BodyState:
    """The state at ``t_s``, linear between the two recorded states around it (held beyond)."""
    if t_s <= states[0].t_s or len(states) == 1:
        return states[0]
    for a, b in itertools.pairwise(states):
        if b.t_s >= t_s:
            w = (t_s - a.t_s) / (b.t_s - a.t_s) if b.t_s > a.t_s else 1.0
            return BodyState(
                t_s,
                a.x_m + w * (b.x_m - a.x_m),
                a.y_m + w * (b.y_m - a.y_m),
                a.theta_rad + w * (b.theta_rad - a.theta_rad),
                a.phi0_rad + w * (b.phi0_rad - a.phi0_rad),
                a.phi1_rad + w * (b.phi1_rad - a.phi1_rad),
            )
    return states[-1]


def _translate(dx: float, dy: float) -> FloatArray:
    return np.array([[1.0, 0.0, dx], [0.0, 1.0, dy], [0.0, 0.0, 1.0]])


def _rotate(angle_rad: float, x_m: float = 0.0, y_m: float = 0.0) -> FloatArray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, x_m], [s, c, y_m], [0.0, 0.0, 1.0]])


def _apply(h: FloatArray, points: FloatArray) -> FloatArray:
    p = np.column_stack((points, np.ones(len(points)))) @ h.T
    out: FloatArray = p[:, :2] / p[:, 2:3]
    return out


def _fixed(points: FloatArray) -> npt.NDArray[np.int32]:
    """Pixel coordinates in OpenCV's 4-bit fixed point (``shift=4``)."""
    return np.round(points * 16.0).astype(np.int32)


@dataclass(frozen=True, slots=True)
class _Texture:
    """A marker with its quiet zone, and the map from its texels to metres around its centre."""

    image: U8Array
    to_local: FloatArray
    half_m: float


class Renderer:
    """Draws frames of ``scene`` as ``spec``'s camera sees it (see the module notes)."""

    def __init__(self, spec: CameraSpec, scene: Scene | None = None) -> None:
        self.spec = spec
        self.scene = scene or Scene()
        sc = self.scene
        self.h_top = spec.plane_homography(sc.top_m)
        self.px_per_m_top = spec.focal_px / (spec.height_m - sc.top_m)
        self.px_per_m_floor = spec.focal_px / spec.height_m
        self.dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, sc.dictionary))
        self._textures: dict[int, _Texture] = {}
        for m in sc.markers:
            self._textures[m.id] = self._texture(m.id, m.side_m)
        for d in sc.dials:
            self._textures[d.marker_id] = self._texture(d.marker_id, d.marker_side_m)
        self._placements = {m.id: _rotate(m.angle_rad, m.x_m, m.y_m) for m in sc.markers}
        self._placed_tex = {
            m.id: self._placements[m.id] @ self._textures[m.id].to_local for m in sc.markers
        }
        self._local_points, self._dial_base, self._marker_rows = self._layout_points()
        self._marker_start = min(self._marker_rows.values())
        self._tex_corners_local = {
            i: _apply(t.to_local, self._tex_corner_texels(t)) for i, t in self._textures.items()
        }
        self.floor = self._floor()
        rng = np.random.default_rng(spec.seed + 7919)
        h, w = spec.height_px, spec.width_px
        self._noise: list[tuple[U8Array, U8Array]] = []
        for _ in range(NOISE_POOL if spec.noise > 0 else 0):
            n = rng.standard_normal((h + NOISE_PAD, w + NOISE_PAD), dtype=np.float32)
            n = np.clip(np.round(n * spec.noise), -255, 255)
            self._noise.append(
                (np.maximum(n, 0).astype(np.uint8), np.maximum(-n, 0).astype(np.uint8))
            )
        self._maps = self._distortion_maps() if spec.distorted else None
        self._led = self._led_patches()

    # ------------------------------------------------------------------ fixed parts

    def _texture(self, marker_id: int, side_m: float) -> _Texture:
        """The marker's bits (6 cells with the black border) and a white cell all round."""
        cell_px = max(4, math.ceil(2.0 * side_m / 6.0 * self.px_per_m_top))
        bits = cv2.aruco.generateImageMarker(self.dictionary, marker_id, 6 * cell_px)
        image = cv2.copyMakeBorder(
            bits, cell_px, cell_px, cell_px, cell_px, cv2.BORDER_CONSTANT, value=255
        )
        sigma = 0.5 * cell_px / (side_m / 6.0 * self.px_per_m_top)
        image = cv2.GaussianBlur(image, (0, 0), sigma)
        n = image.shape[0]
        total_m = side_m * 8.0 / 6.0
        s = total_m / n
        to_local = np.array(
            [[s, 0.0, 0.5 * s - total_m / 2], [0.0, -s, total_m / 2 - 0.5 * s], [0.0, 0.0, 1.0]]
        )
        return _Texture(np.ascontiguousarray(image, dtype=np.uint8), to_local, total_m / 2)

    @staticmethod
    def _tex_corner_texels(tex: _Texture) -> FloatArray:
        n = tex.image.shape[0]
        return np.array([(-0.5, -0.5), (n - 0.5, -0.5), (n - 0.5, n - 0.5), (-0.5, n - 0.5)])

    def _layout_points(self) -> tuple[FloatArray, int, dict[int, int]]:
        """The case-frame points drawn every frame: outline (4), feet, dial centres, mass dots
        (set per frame), then four texture corners per marker (the dials' set per frame)."""
        sc = self.scene
        hx, hy = sc.half_length_m, sc.half_width_m
        rows: list[tuple[float, float]] = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
        rows += list(sc.feet_m)
        dial_base = len(rows)
        rows += [(d.x_m, d.y_m) for d in sc.dials] + [(0.0, 0.0)] * len(sc.dials)
        marker_rows: dict[int, int] = {}
        for m in sc.markers:
            marker_rows[m.id] = len(rows)
            tex = self._textures[m.id]
            rows += [
                tuple(p)
                for p in _apply(self._placements[m.id] @ tex.to_local, self._tex_corner_texels(tex))
            ]
        for d in sc.dials:
            marker_rows[d.marker_id] = len(rows)
            rows += [(0.0, 0.0)] * 4
        return np.array(rows, dtype=np.float64), dial_base, marker_rows

    def _floor(self) -> U8Array:
        """A textured floor (smooth blotches and fine grain, fixed by the seed), in the ideal
        picture: a tracker must not mistake it for anything."""
        spec, sc = self.spec, self.scene
        rng = np.random.default_rng(spec.seed + 104729)
        tex_px = 1024
        # blotches: smooth noise drawn small and enlarged (a wide blur at full size is slow)
        coarse = cv2.resize(
            cv2.GaussianBlur(rng.normal(0, 1, (64, 64)), (0, 0), 1.5),
            (tex_px, tex_px),
            interpolation=cv2.INTER_CUBIC,
        )
        fine = cv2.GaussianBlur(rng.normal(0, 1, (tex_px, tex_px)).astype(np.float32), (0, 0), 1.5)
        tex = coarse / (coarse.std() + 1e-12) * 0.7 + fine / (fine.std() + 1e-12) * 0.3
        tex = np.clip(sc.floor_grey + sc.floor_contrast * tex, 0, 255).astype(np.uint8)
        # The texture covers 2 m x 2 m of floor around the camera's centre.
        span = 2.0
        s = span / tex_px
        to_floor = np.array(
            [[s, 0, spec.centre_x_m - span / 2], [0, -s, spec.centre_y_m + span / 2], [0, 0, 1]]
        )
        m = spec.plane_homography(0.0) @ to_floor
        out: U8Array = cv2.warpPerspective(
            tex, m, spec.size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT
        )
        return out

    def led_pixel(self) -> tuple[float, float]:
        """Where the LED's centre is in the ideal picture."""
        fx, fy = self.scene.led_image_fraction
        return fx * (self.spec.width_px - 1), fy * (self.spec.height_px - 1)

    def _led_patches(self) -> tuple[tuple[int, int, int, int], FloatArray, FloatArray]:
        """The LED's box ``(x0, y0, x1, y1)`` and its pictures off and on (float, over the
        floor)."""
        u, v = self.led_pixel()
        r = max(1.5, self.scene.led_radius_m * self.px_per_m_floor)
        half = math.ceil(3 * r)
        w, h = self.spec.size
        x0, y0 = max(0, int(u) - half), max(0, int(v) - half)
        x1, y1 = min(w, int(u) + half + 2), min(h, int(v) + half + 2)
        base = self.floor[y0:y1, x0:x1].copy()
        centre = _fixed(np.array([[u - x0, v - y0]]))[0]
        off = base.copy()
        cv2.circle(
            off,
            (int(centre[0]), int(centre[1])),
            round(r * 16),
            self.scene.led_off_grey,
            -1,
            cv2.LINE_AA,
            4,
        )
        glow = np.zeros(base.shape, np.float64)
        cv2.circle(glow, (int(centre[0]), int(centre[1])), round(r * 16), 1.0, -1, cv2.LINE_AA, 4)
        glow = np.maximum(glow, cv2.GaussianBlur(glow, (0, 0), r) * 0.8)
        on = off + glow * (self.scene.led_on_grey - off)
        return (x0, y0, x1, y1), off.astype(np.float64), on.astype(np.float64)

    def _distortion_maps(self) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
        """For each sensor pixel, the ideal pixel that lands on it."""
        w, h = self.spec.size
        uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        ideal = self.spec.undistort_pixels(np.column_stack((uu.ravel(), vv.ravel())))
        mx = ideal[:, 0].reshape(h, w).astype(np.float32)
        my = ideal[:, 1].reshape(h, w).astype(np.float32)
        return mx, my

    # ------------------------------------------------------------------ one frame

    def render(
        self,
        states: Sequence[BodyState],
        led_on_fraction: float = 0.0,
        *,
        t0_s: float | None = None,
        t1_s: float | None = None,
        rng: np.random.Generator | None = None,
    ) -> U8Array:
        """A frame exposed from ``t0_s`` to ``t1_s`` (default: the first and last state's
        times), the body as ``states`` say (interpolated), the LED lit that fraction of it."""
        t0 = states[0].t_s if t0_s is None else t0_s
        t1 = states[-1].t_s if t1_s is None else t1_s
        frame = self.floor.copy()
        self._draw_body(frame, states, t0, t1)
        (x0, y0, x1, y1), off, on = self._led
        f = min(1.0, max(0.0, led_on_fraction))
        frame[y0:y1, x0:x1] = np.round(off + f * (on - off)).astype(np.uint8)
        return self.finish(frame, rng)

    def finish(self, frame: U8Array, rng: np.random.Generator | None = None) -> U8Array:
        """The ideal picture through the lens (distortion) and the sensor (noise)."""
        if self._maps is not None:
            frame = np.asarray(
                cv2.remap(
                    frame,
                    self._maps[0],
                    self._maps[1],
                    cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_REPLICATE,
                ),
                dtype=np.uint8,
            )
        if self._noise:
            rng = rng or np.random.default_rng()
            up, down = self._noise[int(rng.integers(len(self._noise)))]
            dy, dx = (int(v) for v in rng.integers(0, NOISE_PAD, 2))
            h, w = frame.shape
            cv2.add(frame, up[dy : dy + h, dx : dx + w], dst=frame)
            cv2.subtract(frame, down[dy : dy + h, dx : dx + w], dst=frame)
        return frame

    def _points(self, state: BodyState) -> FloatArray:
        """Ideal pixels of the case's corners, feet, dial centres and mass dots, and of every
        marker texture's corners, in one product (small numpy calls dominate a frame's cost)."""
        local = self._local_points.copy()
        sc = self.scene
        base = self._dial_base
        for k, d in enumerate(sc.dials):
            phi = state.phi(d.wheel)
            c, s = math.cos(phi), math.sin(phi)
            local[base + len(sc.dials) + k] = (
                d.x_m + d.mass_radius_m * s,
                d.y_m - d.mass_radius_m * c,
            )
            corners = self._tex_corners_local[d.marker_id]
            rot = np.array([[c, -s], [s, c]])
            i = self._marker_rows[d.marker_id]
            local[i : i + 4] = corners @ rot.T + (d.x_m, d.y_m)
        pose = state.pose_matrix()
        out: FloatArray = _apply(self.h_top @ pose, local)
        return out

    def _instants(
        self, states: Sequence[BodyState], t0: float, t1: float, moved_px: float
    ) -> list[BodyState]:
        """Instants across the exposure, close enough for ``moved_px`` of motion to blur."""
        if moved_px < BLUR_STEP_PX / 4 or t1 <= t0:
            return [interpolate(states, 0.5 * (t0 + t1))]
        n = min(MAX_BLUR_STEPS, math.ceil(moved_px / BLUR_STEP_PX) + 1)
        return [interpolate(states, t0 + (i + 0.5) / n * (t1 - t0)) for i in range(n)]

    def _draw_body(self, frame: U8Array, states: Sequence[BodyState], t0: float, t1: float) -> None:
        """The case layer (outline, feet, case markers) at as many instants as its motion over
        the exposure needs, averaged in its box; then each dial the same way in its own box
        (a spinning wheel blurs its dial, not the case)."""
        ends = [self._points(interpolate(states, t)) for t in (t0, t1)]
        shift = np.abs(ends[1] - ends[0])
        dial_rows = (
            np.r_[
                self._dial_base : self._dial_base + 2 * len(self.scene.dials),
                self._marker_rows[self.scene.dials[0].marker_id] : len(shift),
            ]
            if self.scene.dials
            else np.array([], np.int64)
        )
        case_moved = float(np.max(np.delete(shift, dial_rows, axis=0)))
        dial_moved = float(np.max(shift[dial_rows])) if len(dial_rows) else 0.0
        case_at = self._instants(states, t0, t1, case_moved)
        pts = [self._points(s) for s in case_at]
        box = self._box(np.concatenate([p[:4] for p in pts]), frame.shape, 3)
        if box is None:
            return  # the body is out of the picture
        x0, y0, x1, y1 = box
        self._average(frame, box, self.floor[y0:y1, x0:x1], self._draw_case, case_at, pts)
        dial_at = (
            case_at
            if dial_moved < BLUR_STEP_PX / 4
            else self._instants(states, t0, t1, max(dial_moved, case_moved))
        )
        dial_pts = pts if dial_at is case_at else [self._points(s) for s in dial_at]
        for k, d in enumerate(self.scene.dials):
            centres = np.array([p[self._dial_base + k] for p in dial_pts])
            r = d.radius_m * self.px_per_m_top
            dbox = self._box(np.concatenate((centres - r, centres + r)), frame.shape, 2)
            if dbox is None:
                continue
            dx0, dy0, dx1, dy1 = dbox
            background = frame[dy0:dy1, dx0:dx1].copy()
            draw = functools.partial(self._draw_dial, k)
            self._average(frame, dbox, background, draw, dial_at, dial_pts)

    @staticmethod
    def _box(
        points: FloatArray, shape: tuple[int, ...], margin: int
    ) -> tuple[int, int, int, int] | None:
        """The pixel box ``(x0, y0, x1, y1)`` around ``points``, clipped; None if empty."""
        h, w = shape[:2]
        x0 = max(0, math.floor(points[:, 0].min()) - margin)
        y0 = max(0, math.floor(points[:, 1].min()) - margin)
        x1 = min(w, math.ceil(points[:, 0].max()) + margin + 1)
        y1 = min(h, math.ceil(points[:, 1].max()) + margin + 1)
        return None if x1 <= x0 or y1 <= y0 else (x0, y0, x1, y1)

    @staticmethod
    def _average(
        frame: U8Array,
        box: tuple[int, int, int, int],
        background: U8Array,
        draw: Callable[[U8Array, BodyState, FloatArray, int, int], None],
        instants: Sequence[BodyState],
        points: Sequence[FloatArray],
    ) -> None:
        """``draw`` each instant over ``background`` in ``box`` of ``frame``; keep the mean."""
        x0, y0, x1, y1 = box
        target = frame[y0:y1, x0:x1]
        if len(instants) == 1:
            target[...] = background
            draw(target, instants[0], points[0], x0, y0)
            return
        acc = np.zeros(target.shape, np.float32)
        canvas = np.empty_like(target)
        for state, pts in zip(instants, points, strict=True):
            canvas[...] = background
            draw(canvas, state, pts, x0, y0)
            acc += canvas
        target[...] = np.round(acc / len(instants)).astype(np.uint8)

    def _draw_case(
        self, canvas: U8Array, state: BodyState, pts: FloatArray, ox: int, oy: int
    ) -> None:
        """The case top, its feet's screws and its markers, at one instant."""
        sc = self.scene
        local = pts - (ox, oy)
        fixed = _fixed(local).tolist()
        cv2.fillConvexPoly(canvas, np.array(fixed[:4], np.int32), sc.case_grey, cv2.LINE_AA, 4)
        foot_r = int(0.004 * self.px_per_m_top * 16)
        for i in range(4, 4 + len(sc.feet_m)):
            cv2.circle(canvas, fixed[i], foot_r, 150, -1, cv2.LINE_AA, 4)
        boxes = self._marker_boxes(local, canvas.shape)
        to_canvas = _translate(-ox, -oy) @ self.h_top @ state.pose_matrix()
        for k, m in enumerate(sc.markers):
            self._warp(canvas, to_canvas @ self._placed_tex[m.id], m.id, boxes[k])

    def _marker_boxes(self, local: FloatArray, shape: tuple[int, ...]) -> list[list[int]]:
        """Every marker's pixel box in canvas coordinates (one numpy pass for all of them)."""
        h, w = shape[:2]
        quads = local[self._marker_start :].reshape(-1, 4, 2)
        lo = np.floor(quads.min(axis=1)).astype(np.int64) - 1
        hi = np.ceil(quads.max(axis=1)).astype(np.int64) + 2
        out: list[list[int]] = np.column_stack((np.maximum(lo, 0), np.minimum(hi, (w, h)))).tolist()
        return out

    def _draw_dial(
        self, k: int, canvas: U8Array, state: BodyState, pts: FloatArray, ox: int, oy: int
    ) -> None:
        """Dial ``k`` (disc, turning marker, the eccentric's dot) at one instant."""
        sc = self.scene
        d = sc.dials[k]
        local = pts - (ox, oy)
        scale16 = self.px_per_m_top * 16
        centre = _fixed(local[self._dial_base + k : self._dial_base + k + 1]).tolist()[0]
        cv2.circle(canvas, centre, int(d.radius_m * scale16), 245, -1, cv2.LINE_AA, 4)
        box = self._marker_boxes(local, canvas.shape)[len(sc.markers) + k]
        to_canvas = _translate(-ox, -oy) @ self.h_top @ state.pose_matrix()
        place = _rotate(state.phi(d.wheel), d.x_m, d.y_m)
        self._warp(
            canvas, to_canvas @ place @ self._textures[d.marker_id].to_local, d.marker_id, box
        )
        dot = _fixed(local[self._dial_base + len(sc.dials) + k :][:1]).tolist()[0]
        cv2.circle(canvas, dot, int(0.0025 * scale16), 30, -1, cv2.LINE_AA, 4)

    def _warp(
        self, canvas: U8Array, tex_to_canvas: FloatArray, marker_id: int, box: list[int]
    ) -> None:
        """Warp a marker's texture into the box ``(x0, y0, x1, y1)`` of ``canvas``."""
        x0, y0, x1, y1 = box
        if x1 <= x0 or y1 <= y0:
            return
        m = tex_to_canvas.copy()
        m[0] -= x0 * m[2]
        m[1] -= y0 * m[2]
        cv2.warpPerspective(
            self._textures[marker_id].image,
            m,
            (x1 - x0, y1 - y0),
            dst=canvas[y0:y1, x0:x1],
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_TRANSPARENT,
        )

    # ------------------------------------------------------------------ ground truth in pixels

    def marker_corners(self, state: BodyState) -> dict[int, FloatArray]:
        """Sensor pixels of every marker's four corners (ArUco's order: top-left, top-right,
        bottom-right, bottom-left), for tests and drawings."""
        out: dict[int, FloatArray] = {}
        to_img = self.h_top @ state.pose_matrix()
        placed = [(m, _rotate(m.angle_rad, m.x_m, m.y_m)) for m in self.scene.markers]
        for d in self.scene.dials:
            phi = state.phi(d.wheel)
            placed.append(
                (
                    Marker(d.marker_id, d.x_m, d.y_m, d.marker_side_m, phi),
                    _rotate(phi, d.x_m, d.y_m),
                )
            )
        for m, place in placed:
            s = m.side_m / 2
            ideal = _apply(to_img @ place, np.array([(-s, s), (s, s), (s, -s), (-s, -s)]))
            out[m.id] = self.spec.distort_pixels(ideal) if self.spec.distorted else ideal
        return out
