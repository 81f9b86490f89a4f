"""The simulated camera's options as text: ``camera:sim?noise=3&fps=30`` or ``--camera noise=3``.

Every option is a field of :class:`~.optics.CameraSpec` by its name (``size=WxH`` sets both
sides); a bad name or value is a one-line :class:`~eccbridge.errors.UsageError`.
"""

from __future__ import annotations

import dataclasses
import urllib.parse
from collections.abc import Iterable

from eccbridge.errors import UsageError

from .optics import CameraSpec

HELP: dict[str, str] = {
    "size": "picture size WxH in pixels (640x480)",
    "fps": "frames per second (60)",
    "height_m": "lens above the floor, metres (1.0)",
    "view_m": "floor width seen across the picture, metres (0.5)",
    "centre_x_m": "floor point below the lens, x (0)",
    "centre_y_m": "floor point below the lens, y (0)",
    "tilt_deg": "camera tilt from straight down (0)",
    "tilt_azimuth_deg": "direction of the tilt (0: towards +x)",
    "roll_deg": "rotation about the optical axis (0)",
    "k1": "radial lens distortion k1 (0; negative: barrel)",
    "k2": "radial lens distortion k2 (0)",
    "exposure_s": "shutter time (0.004)",
    "noise": "sensor noise sigma in grey levels (2)",
    "drop_rate": "probability that a frame is lost (0)",
    "latency_s": "delay from the end of an exposure to the frame's delivery (0)",
    "offset_s": "camera clock at device time 0 (0)",
    "drift_ppm": "camera clock rate error in ppm (0)",
    "seed": "random seed of noise, drops and floor (0)",
    "jpeg_quality": "quality of the video file's Motion-JPEG (90)",
}


def spec_from_items(items: Iterable[tuple[str, str]], base: CameraSpec | None = None) -> CameraSpec:
    """A camera spec from ``(name, text)`` pairs over ``base`` (default: the defaults)."""
    values: dict[str, object] = {}
    fields = {f.name: f for f in dataclasses.fields(CameraSpec)}
    for name, text in items:
        key = name.strip()
        try:
            if key == "size":
                w, _, h = text.lower().partition("x")
                values["width_px"], values["height_px"] = int(w), int(h)
            elif key in fields and key not in ("width_px", "height_px"):
                kind = fields[key].type
                values[key] = int(text) if kind in ("int", int) else float(text)
            else:
                raise UsageError(
                    f"unknown simulated camera option {key!r} (known: {', '.join(HELP)})"
                )
        except ValueError:
            raise UsageError(f"simulated camera option {key}: {text!r} is not a number") from None
    return dataclasses.replace(base or CameraSpec(), **values)  # type: ignore[arg-type]


def spec_from_query(query: str, base: CameraSpec | None = None) -> CameraSpec:
    """A camera spec from a URL query (``noise=3&fps=30``)."""
    return spec_from_items(urllib.parse.parse_qsl(query, keep_blank_values=True), base)


def spec_from_assignments(texts: Iterable[str], base: CameraSpec | None = None) -> CameraSpec:
    """A camera spec from ``NAME=VALUE`` texts (the CLI's repeated ``--camera``)."""
    items = []
    for text in texts:
        name, sep, value = text.partition("=")
        if not sep:
            raise UsageError(f"a camera option is NAME=VALUE, got {text!r}")
        items.append((name, value))
    return spec_from_items(items, base)
