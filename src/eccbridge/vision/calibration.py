"""The camera's calibration: from pixels to metres on the plane of the case's markers.

A calibration maps a (lens-corrected) pixel to a point of the horizontal plane at the height of
the markers on the case's top, in metres, in a frame fixed to the floor. It is made one of three
ways, saved to a TOML file and reused (:meth:`Calibration.save`, :func:`load`):

* **from the rig itself** (:func:`from_rig`): frames of the rig standing at its start; the case's
  markers, at their known places, give the map, and the frame is the rig's start pose (x along
  the case, y to its left), which is the simulator's world frame. A similarity (scale, rotation,
  shift) by default, fitted to every marker corner of every frame (noise averages out); a full
  homography (``model="homography"``) for a camera that does not look straight down, though a
  board spanning the view fixes perspective far better.
* **from one loose marker** (:func:`from_marker`): a marker of known printed size lying on that
  plane, the frame at its centre (x along its top edge).
* **from a ChArUco board** (:func:`from_charuco`): intrinsics and lens distortion from views of
  the board, and the plane from the board lying flat (raised by the case's marker height).
* **the paper's plain scale** (:func:`from_scale`, ``60px=10mm``): metres per pixel, origin at
  the picture's centre, y up.

The file also holds the marker layout and the sync LED's place in the picture. Loading checks
everything and that the calibration fits the camera or video it is used with (its size).
"""

from __future__ import annotations

import functools
import math
import re
import tomllib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import numpy.typing as npt

from eccbridge.vision.errors import CalibrationError, TrackingError
from eccbridge.vision.layout import MarkerLayout

FloatArray = npt.NDArray[np.float64]
U8Array = npt.NDArray[np.uint8]
FORMAT_VERSION = 1
METHODS = ("rig", "marker", "charuco", "scale")


@dataclass(frozen=True, slots=True)
class LedRegion:
    """Where the sync LED is in the picture: centre and radius in (sensor) pixels."""

    x_px: float
    y_px: float
    radius_px: float = 4.0


@dataclass(frozen=True)
class Calibration:
    """Pixels to plane metres for one camera size (see the module notes)."""

    width_px: int
    height_px: int
    homography: FloatArray
    """Lens-corrected pixels ``(u, v, 1)`` to plane metres ``(x, y, 1)``."""
    method: str
    camera_matrix: FloatArray | None = None
    distortion: FloatArray | None = None
    led: LedRegion | None = None
    layout: MarkerLayout = field(default_factory=MarkerLayout)
    residual_px: float = math.nan
    """RMS distance between the markers' detected and calibrated corners (pixels)."""
    source: str = ""

    def __post_init__(self) -> None:
        h = np.asarray(self.homography, dtype=np.float64)
        if h.shape != (3, 3) or not np.isfinite(h).all() or abs(np.linalg.det(h)) < 1e-30:
            raise CalibrationError("the homography must be an invertible 3x3 matrix")
        if self.method not in METHODS:
            raise CalibrationError(f"method must be one of {', '.join(METHODS)}")
        if not (16 <= self.width_px <= 16384 and 16 <= self.height_px <= 16384):
            raise CalibrationError(f"bad picture size {self.width_px}x{self.height_px}")
        if (self.camera_matrix is None) != (self.distortion is None):
            raise CalibrationError("camera_matrix and distortion go together")
        if self.camera_matrix is not None and np.asarray(self.camera_matrix).shape != (3, 3):
            raise CalibrationError("camera_matrix must be 3x3")

    # ------------------------------------------------------------------ mapping

    def undistort(self, pixels: FloatArray) -> FloatArray:
        """Lens-corrected pixels of sensor pixels ``(n, 2)`` (the same without intrinsics)."""
        pts = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        if self.camera_matrix is None or self.distortion is None:
            return pts
        import cv2

        k = self.camera_matrix
        out = cv2.undistortPoints(pts.reshape(-1, 1, 2), k, self.distortion, P=k)
        return np.asarray(out, dtype=np.float64).reshape(-1, 2)

    def distort(self, pixels: FloatArray) -> FloatArray:
        """Sensor pixels of lens-corrected pixels ``(n, 2)``."""
        pts = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        if self.camera_matrix is None or self.distortion is None:
            return pts
        import cv2

        k = self.camera_matrix
        norm = np.column_stack(
            ((pts[:, 0] - k[0, 2]) / k[0, 0], (pts[:, 1] - k[1, 2]) / k[1, 1], np.ones(len(pts)))
        )
        out, _ = cv2.projectPoints(norm, np.zeros(3), np.zeros(3), k, self.distortion)
        return np.asarray(out, dtype=np.float64).reshape(-1, 2)

    def to_plane(self, pixels: FloatArray) -> FloatArray:
        """Plane metres ``(n, 2)`` of sensor pixels ``(n, 2)``."""
        return _apply(self.homography, self.undistort(pixels))

    def to_pixels(self, points_m: FloatArray) -> FloatArray:
        """Sensor pixels of plane points ``(n, 2)``."""
        ideal = _apply(self.inverse, np.asarray(points_m, np.float64))
        return self.distort(ideal)

    @functools.cached_property
    def inverse(self) -> FloatArray:
        """Plane metres to lens-corrected pixels."""
        out: FloatArray = np.linalg.inv(np.asarray(self.homography, dtype=np.float64))
        return out

    @property
    def px_per_m(self) -> float:
        """Pixels per metre at the picture's centre (for pixel tolerances)."""
        c = np.array(
            [[self.width_px / 2, self.height_px / 2], [self.width_px / 2 + 1, self.height_px / 2]]
        )
        p = self.to_plane(c)
        return 1.0 / float(np.hypot(*(p[1] - p[0])))

    def check_size(self, width_px: int, height_px: int, what: str) -> None:
        """Refuse a picture of another size than the calibration's."""
        if (width_px, height_px) != (self.width_px, self.height_px):
            raise CalibrationError(
                f"the calibration is for {self.width_px}x{self.height_px} pictures, {what} is "
                f"{width_px}x{height_px}; calibrate this camera at this size "
                "(eccbridge track calibrate)"
            )

    def with_led(self, led: LedRegion | None) -> Calibration:
        """The same calibration with the sync LED at ``led``."""
        return replace(self, led=led)

    # ------------------------------------------------------------------ file

    def as_toml(self) -> str:
        """The calibration file's text."""

        def mat(a: FloatArray) -> str:
            return (
                "["
                + ", ".join(
                    "[" + ", ".join(repr(float(v)) for v in row) + "]" for row in np.asarray(a)
                )
                + "]"
            )

        lines = [
            "# eccbridge camera calibration (eccbridge track calibrate); docs/tracking.md",
            f"version = {FORMAT_VERSION}",
            f'method = "{self.method}"',
            f"source = {_quote(self.source)}",
            f"width_px = {self.width_px}",
            f"height_px = {self.height_px}",
            "# lens-corrected pixels (u, v, 1) -> plane metres (x, y, 1)",
            f"homography = {mat(self.homography)}",
            f"residual_px = {float(self.residual_px)!r}".replace("nan", "nan"),
            "",
        ]
        if self.camera_matrix is not None and self.distortion is not None:
            lines += [
                "[intrinsics]",
                f"camera_matrix = {mat(self.camera_matrix)}",
                "distortion = ["
                + ", ".join(repr(float(v)) for v in np.ravel(self.distortion))
                + "]",
                "",
            ]
        if self.led is not None:
            lines += [
                "[led]",
                f"x_px = {self.led.x_px!r}",
                f"y_px = {self.led.y_px!r}",
                f"radius_px = {self.led.radius_px!r}",
                "",
            ]
        lines.append(self.layout.as_toml())
        return "\n".join(lines)

    def save(self, path: Path) -> None:
        """Write the TOML file (a path that cannot be written is a usage error)."""
        try:
            path.write_text(self.as_toml(), encoding="utf-8")
        except OSError as exc:
            raise CalibrationError(f"cannot write {path}: {exc.strerror or exc}") from None


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _apply(h: FloatArray, points: FloatArray) -> FloatArray:
    p = np.column_stack((points, np.ones(len(points)))) @ np.asarray(h).T
    out: FloatArray = p[:, :2] / p[:, 2:3]
    return out


def _matrix(value: object, shape: tuple[int, ...], name: str) -> FloatArray:
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise CalibrationError(f"{name} must be numbers") from None
    if a.shape != shape or not np.isfinite(a).all():
        raise CalibrationError(f"{name} must be {'x'.join(map(str, shape))} finite numbers")
    return a


def load(path: Path) -> Calibration:
    """Read a calibration file; anything wrong with it is one :class:`CalibrationError` line."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise CalibrationError(f"cannot read calibration {path}: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise CalibrationError(f"{path}: not a valid TOML file: {exc}") from None
    try:
        if data.get("version") != FORMAT_VERSION:
            raise CalibrationError(f"version must be {FORMAT_VERSION}")
        intr = data.get("intrinsics")
        k = dist = None
        if intr is not None:
            k = _matrix(intr.get("camera_matrix"), (3, 3), "camera_matrix")
            dist = np.array(intr.get("distortion"), dtype=np.float64).ravel()
            if dist.size not in (4, 5, 8, 12, 14) or not np.isfinite(dist).all():
                raise CalibrationError("distortion must be 4, 5, 8, 12 or 14 numbers")
        led = None
        if "led" in data:
            t = data["led"]
            led = LedRegion(float(t["x_px"]), float(t["y_px"]), float(t.get("radius_px", 4.0)))
        return Calibration(
            width_px=int(data["width_px"]),
            height_px=int(data["height_px"]),
            homography=_matrix(data.get("homography"), (3, 3), "homography"),
            method=str(data.get("method", "")),
            camera_matrix=k,
            distortion=dist,
            led=led,
            layout=MarkerLayout.from_toml(data.get("layout", {})),
            residual_px=float(data.get("residual_px", math.nan)),
            source=str(data.get("source", "")),
        )
    except CalibrationError as exc:
        raise CalibrationError(f"{path}: {exc}") from None
    except (KeyError, TypeError, ValueError) as exc:
        raise CalibrationError(f"{path}: missing or bad entry {exc}") from None


# ---------------------------------------------------------------------- fitting


def fit_similarity(src: FloatArray, dst: FloatArray) -> FloatArray:
    """The scale-rotation-shift ``(3, 3)`` that best maps ``src`` onto ``dst`` (both ``(n, 2)``,
    least squares, allowing a mirror: pictures have y down, the plane y up)."""
    best: FloatArray | None = None
    best_err = math.inf
    for flip in (1.0, -1.0):
        f = np.diag((1.0, flip))
        s = src @ f
        ms, md = s.mean(axis=0), dst.mean(axis=0)
        a, b = s - ms, dst - md
        sxx = float((a**2).sum())
        if sxx <= 0:
            raise CalibrationError("the calibration points all coincide")
        c = float((a * b).sum())
        d = float((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum())
        scale = math.hypot(c, d) / sxx
        ang = math.atan2(d, c)
        rot = scale * np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
        lin, t = rot @ f, md - rot @ ms
        m = np.array([[lin[0, 0], lin[0, 1], t[0]], [lin[1, 0], lin[1, 1], t[1]], [0, 0, 1.0]])
        err = float(((_apply(m, src) - dst) ** 2).sum())
        if err < best_err:
            best, best_err = m, err
    assert best is not None
    return best


def fit_plane(pixels: FloatArray, plane_m: FloatArray, model: str) -> FloatArray:
    """``similarity`` or ``homography`` from lens-corrected pixels to plane metres."""
    if model == "similarity":
        return fit_similarity(pixels, plane_m)
    if model != "homography":
        raise CalibrationError(f"model must be similarity or homography, got {model!r}")
    if len(pixels) < 4:
        raise CalibrationError("a homography needs at least 4 points")
    import cv2

    h, _ = cv2.findHomography(pixels, plane_m, 0)
    if h is None:
        raise CalibrationError("the points do not determine a homography")
    return np.asarray(h, dtype=np.float64)


def _residual_px(h: FloatArray, pixels: FloatArray, plane_m: FloatArray) -> float:
    back = _apply(np.asarray(np.linalg.inv(h), dtype=np.float64), plane_m)
    return float(np.sqrt(((back - pixels) ** 2).sum(axis=1).mean()))


def from_scale(
    spec: str, width_px: int, height_px: int, layout: MarkerLayout | None = None
) -> Calibration:
    """The paper's plain scale, ``"60px=10mm"`` (units px and mm, cm or m), origin at the
    picture's centre, x right and y up."""
    m = re.fullmatch(r"\s*([0-9.]+)\s*px\s*=\s*([0-9.]+)\s*(mm|cm|m)\s*", spec)
    if m is None:
        raise CalibrationError(f"a scale is like 60px=10mm, got {spec!r}")
    px, length = float(m.group(1)), float(m.group(2))
    metres = length * {"mm": 1e-3, "cm": 1e-2, "m": 1.0}[m.group(3)]
    if not (px > 0 and metres > 0):
        raise CalibrationError(f"both sides of the scale must be > 0, got {spec!r}")
    s = metres / px
    cx, cy = (width_px - 1) / 2, (height_px - 1) / 2
    h = np.array([[s, 0.0, -s * cx], [0.0, -s, s * cy], [0.0, 0.0, 1.0]])
    return Calibration(
        width_px,
        height_px,
        h,
        "scale",
        layout=layout or MarkerLayout(),
        source=f"plain scale {spec.strip()}",
    )


@dataclass
class _Pairs:
    pixels: list[FloatArray] = field(default_factory=list)
    plane: list[FloatArray] = field(default_factory=list)
    frames: int = 0


def _collect(
    frames: Iterable[U8Array],
    layout: MarkerLayout,
    known: dict[int, FloatArray],
    camera_matrix: FloatArray | None,
    distortion: FloatArray | None,
) -> _Pairs:
    """Detected corners of the markers whose plane corners ``known`` gives, over all frames."""
    import cv2

    from eccbridge.vision.tracker import MarkerDetector

    detector = MarkerDetector(layout.dictionary)
    pairs = _Pairs()
    for image in frames:
        found = detector.detect(image)
        got = [(found[i], known[i]) for i in sorted(found) if i in known]
        if not got:
            continue
        pairs.frames += 1
        px = np.concatenate([g[0] for g in got])
        if camera_matrix is not None and distortion is not None:
            px = np.asarray(
                cv2.undistortPoints(
                    px.reshape(-1, 1, 2), camera_matrix, distortion, P=camera_matrix
                ),
                np.float64,
            ).reshape(-1, 2)
        pairs.pixels.append(px)
        pairs.plane.append(np.concatenate([g[1] for g in got]))
    return pairs


def _from_pairs(
    pairs: _Pairs,
    size: tuple[int, int],
    method: str,
    model: str,
    layout: MarkerLayout,
    source: str,
    camera_matrix: FloatArray | None = None,
    distortion: FloatArray | None = None,
) -> Calibration:
    if not pairs.frames:
        raise TrackingError(f"calibration: no calibration marker found in {source}")
    px, plane = np.concatenate(pairs.pixels), np.concatenate(pairs.plane)
    h = fit_plane(px, plane, model)
    return Calibration(
        size[0],
        size[1],
        h,
        method,
        camera_matrix,
        distortion,
        layout=layout,
        residual_px=_residual_px(h, px, plane),
        source=f"{source} ({pairs.frames} frames, {model})",
    )


def from_rig(
    frames: Iterable[U8Array],
    size: tuple[int, int],
    *,
    layout: MarkerLayout | None = None,
    model: str = "similarity",
    source: str = "the rig at rest",
    camera_matrix: FloatArray | None = None,
    distortion: FloatArray | None = None,
) -> Calibration:
    """From frames of the rig standing at its start (the frame: its start pose)."""
    layout = layout or MarkerLayout()
    known = {m.id: m.corners() for m in layout.case}
    pairs = _collect(frames, layout, known, camera_matrix, distortion)
    return _from_pairs(pairs, size, "rig", model, layout, source, camera_matrix, distortion)


def from_marker(
    frames: Iterable[U8Array],
    size: tuple[int, int],
    marker_id: int,
    side_m: float,
    *,
    layout: MarkerLayout | None = None,
    model: str = "similarity",
    source: str = "a loose marker",
    camera_matrix: FloatArray | None = None,
    distortion: FloatArray | None = None,
) -> Calibration:
    """From a loose marker ``marker_id`` of side ``side_m`` lying on the plane (frame at its
    centre, x along its top edge)."""
    if not side_m > 0:
        raise CalibrationError(f"the marker's side must be > 0, got {side_m}")
    layout = layout or MarkerLayout()
    s = side_m / 2
    known = {marker_id: np.array([(-s, s), (s, s), (s, -s), (-s, -s)])}
    pairs = _collect(frames, layout, known, camera_matrix, distortion)
    return _from_pairs(pairs, size, "marker", model, layout, f"{source}, marker {marker_id}",
                       camera_matrix, distortion)  # fmt: skip


@dataclass(frozen=True, slots=True)
class Board:
    """A ChArUco board: squares across and down, square and marker sides, its dictionary."""

    columns: int = 7
    rows: int = 5
    square_m: float = 0.04
    marker_m: float = 0.03
    dictionary: str = "DICT_5X5_100"

    def __post_init__(self) -> None:
        if self.columns < 3 or self.rows < 3 or not 0 < self.marker_m < self.square_m:
            raise CalibrationError("a board needs >= 3x3 squares and 0 < marker < square")

    def build(self) -> object:
        """The OpenCV board object."""
        import cv2

        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((self.columns, self.rows), self.square_m, self.marker_m, d)


def from_charuco(
    frames: Sequence[U8Array],
    size: tuple[int, int],
    board: Board,
    *,
    plane_frame: int = -1,
    plane_height_m: float = 0.0,
    origin_m: tuple[float, float] = (0.0, 0.0),
    layout: MarkerLayout | None = None,
    source: str = "a ChArUco board",
) -> Calibration:
    """Intrinsics and distortion from every view of ``board``; the plane from view
    ``plane_frame`` (the board lying flat), raised by ``plane_height_m`` (the case's marker
    height above the board). The plane's frame: x along the board's columns, y up the board as
    printed, the board's top-left corner at ``origin_m``."""
    import cv2

    cb = board.build()
    detector = cv2.aruco.CharucoDetector(cb)  # type: ignore[arg-type]
    views: list[tuple[FloatArray, FloatArray, int]] = []
    for i, image in enumerate(frames):
        corners, ids, _, _ = detector.detectBoard(image)
        if ids is None or len(ids) < 6:
            continue
        obj, img = cb.matchImagePoints(corners, ids)  # type: ignore[attr-defined]
        if obj is None or len(obj) < 6:
            continue
        views.append((np.asarray(obj, np.float32), np.asarray(img, np.float32), i))
    if len(views) < 3:
        raise TrackingError(
            f"calibration: the board is seen in {len(views)} frames of {source}; "
            "need at least 3 (and views at several angles)"
        )
    rms, k_raw, dist_raw, _, _ = cv2.calibrateCamera(
        [v[0] for v in views],
        [v[1] for v in views],
        size,
        None,
        None,
        flags=cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
    )
    k: FloatArray = np.asarray(k_raw, np.float64)
    dist: FloatArray = np.asarray(dist_raw, np.float64).ravel()
    index = plane_frame if plane_frame >= 0 else len(frames) + plane_frame
    flat = [v for v in views if v[2] == index]
    if not flat:
        raise TrackingError(f"calibration: the board is not seen in the plane frame {index}")
    obj, img, _ = flat[0]
    ok, rvec, tvec = cv2.solvePnP(obj, img, k, dist)
    if not ok:
        raise TrackingError("calibration: the board's pose in the plane frame is not found")
    rot, _ = cv2.Rodrigues(rvec)
    t = np.asarray(tvec, np.float64).ravel()
    # board frame: x along columns, y down the board, z into it; the raised plane is z = -h
    to_px = k @ np.column_stack((rot[:, 0], rot[:, 1], -plane_height_m * rot[:, 2] + t))
    to_frame = np.array([[1.0, 0.0, origin_m[0]], [0.0, -1.0, origin_m[1]], [0.0, 0.0, 1.0]])
    h = to_frame @ np.linalg.inv(to_px)  # y up the board, its corner at origin_m
    h /= h[2, 2]
    return Calibration(
        size[0],
        size[1],
        h,
        "charuco",
        k,
        dist,
        layout=layout or MarkerLayout(),
        residual_px=float(rms),
        source=f"{source} ({len(views)} views, plane from frame {index}, "
        f"raised {plane_height_m:g} m)",
    )


def find_led(frames: Sequence[U8Array], *, min_contrast: float = 40.0) -> LedRegion:
    """The sync LED in a clip of the rig at rest: the spot that switches between two levels.

    Per pixel (on a 4x smaller picture first), the spread between its dark and bright levels
    over the clip and the share of frames that sit near one of the two: the LED alone is both
    bright-against-dark and two-levelled (noise is neither, a moving body is not still). The
    spot is then measured at full size: the centroid and radius of the pixels that switch.
    """
    import cv2

    if len(frames) < 10:
        raise TrackingError("finding the LED needs a clip (at least 10 frames) with it blinking")
    h, w = frames[0].shape[:2]
    small = np.stack(
        [cv2.resize(f, (w // 4, h // 4), interpolation=cv2.INTER_AREA) for f in frames]
    ).astype(np.float32)
    lo, hi = np.percentile(small, 5, axis=0), np.percentile(small, 95, axis=0)
    spread = hi - lo
    near = ((small - lo) < 0.25 * spread) | ((hi - small) < 0.25 * spread)
    score = spread * near.mean(axis=0)
    by, bx = np.unravel_index(int(np.argmax(score)), score.shape)
    if spread[by, bx] < min_contrast:
        raise TrackingError(
            f"no blinking LED found in the clip (the most changing spot spans "
            f"{spread[by, bx]:.0f} grey levels); give its place with --led X,Y"
        )
    x0, y0 = max(0, 4 * bx - 24), max(0, 4 * by - 24)
    x1, y1 = min(w, 4 * bx + 28), min(h, 4 * by + 28)
    full = np.stack([f[y0:y1, x0:x1] for f in frames]).astype(np.float32)
    sp = np.percentile(full, 95, axis=0) - np.percentile(full, 5, axis=0)
    on = sp > 0.5 * sp.max()
    yy, xx = np.nonzero(on)
    radius = max(1.5, 0.8 * math.sqrt(len(xx) / math.pi))
    return LedRegion(float(xx.mean() + x0), float(yy.mean() + y0), float(radius))
