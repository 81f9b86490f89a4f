"""The ``--pose`` spellings: where the control loop's pose comes from.

``truth`` (the default: a simulated rig's ground truth), ``camera:0`` or ``camera:/dev/video2``
(a live camera through OpenCV), ``camera:sim`` or ``camera:sim?noise=3&fps=30`` (the simulated
camera filming an in-process ``sim://`` rig), ``udp:9000`` or ``udp:0.0.0.0:9000`` (JSON lines
from a motion-capture program; 127.0.0.1 unless an address is given).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from eccbridge.errors import UsageError

PoseKind = Literal["truth", "camera", "sim", "udp"]
POSE_HELP = (
    "Where the body's pose comes from: truth (a simulated rig's ground truth), camera:N or "
    "camera:/dev/videoN (a camera; with --calib), camera:sim[?option=value&...] (the simulated "
    "camera on a sim:// port), udp:[HOST:]PORT (JSON lines {t, x, y, theta}; 127.0.0.1 by default)."
)


@dataclass(frozen=True, slots=True)
class PoseSpec:
    """A parsed ``--pose``: its kind and what it names (camera, options, UDP host and port)."""

    kind: PoseKind
    target: str = ""
    port: int = 0

    @property
    def label(self) -> str:
        """How summaries name it."""
        if self.kind == "truth":
            return "ground truth"
        if self.kind == "udp":
            return f"udp {self.target}:{self.port}"
        return "simulated camera" if self.kind == "sim" else f"camera {self.target}"


def parse_pose(text: str) -> PoseSpec:
    """The :class:`PoseSpec` of a ``--pose`` value (a bad one is a one-line usage error)."""
    t = text.strip()
    if t in ("", "truth"):
        return PoseSpec("truth")
    kind, sep, rest = t.partition(":")
    if not sep or not rest:
        raise UsageError(f"--pose {text!r}: expected truth, camera:N, camera:sim or udp:PORT")
    if kind == "camera":
        if rest == "sim" or rest.startswith("sim?"):
            return PoseSpec("sim", rest.partition("?")[2])
        return PoseSpec("camera", rest)
    if kind == "udp":
        host, _, port_text = rest.rpartition(":")
        try:
            port = int(port_text)
        except ValueError:
            raise UsageError(f"--pose {text!r}: the UDP port must be a number") from None
        if not 0 < port <= 65535:
            raise UsageError(f"--pose {text!r}: the UDP port must be in 1..65535")
        return PoseSpec("udp", host or "127.0.0.1", port)
    raise UsageError(f"--pose {text!r}: unknown source {kind!r} (truth, camera, udp)")
