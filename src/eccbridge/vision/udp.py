"""An external pose source for motion-capture users: JSON lines over UDP.

Each datagram holds one or more lines ``{"t": 12.5, "x": 0.031, "y": -0.002, "theta": 0.01}``
(seconds on the sender's clock, metres, radians; ``t`` may be left out). The socket is bound to
127.0.0.1 unless another address is given, so a pose source is never open to the network by
accident. A thread receives; the control loop reads the newest pose; a line that is not such an
object is counted and skipped (:attr:`UdpPoseSource.bad_lines`). When nothing usable has come for
``lost_after_s`` the call raises :class:`~eccbridge.vision.errors.TrackingError`.
"""

from __future__ import annotations

import json
import math
import socket
import threading
from collections.abc import Callable

from eccbridge.control.loop import Pose
from eccbridge.errors import UsageError
from eccbridge.rig import Sample
from eccbridge.vision.live import StalePose

DEFAULT_HOST = "127.0.0.1"
MAX_DATAGRAM = 65_535


def parse_line(line: str) -> tuple[float, float, float, float] | None:
    """``(t, x, y, theta)`` from one JSON line, or None if it is not a pose."""
    try:
        obj = json.loads(line)
    except ValueError:
        return None
    if not isinstance(obj, dict):
        return None
    try:
        x, y = float(obj["x"]), float(obj["y"])
        theta = float(obj.get("theta", 0.0))
        t = float(obj.get("t", math.nan))
    except (KeyError, TypeError, ValueError):
        return None
    if not all(math.isfinite(v) for v in (x, y, theta)):
        return None
    return t, x, y, theta


class UdpPoseSource:
    """Poses received on ``host:port`` (see the module notes)."""

    def __init__(
        self,
        port: int,
        host: str = DEFAULT_HOST,
        *,
        clock: Callable[[], float],
        lost_after_s: float = 0.5,
        first_pose_s: float = 5.0,
    ) -> None:
        if not 0 <= port <= 65535:
            raise UsageError(f"UDP port must be in 0..65535, got {port}")
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host, port))
        except OSError as exc:
            self.sock.close()
            raise UsageError(f"cannot listen on udp {host}:{port}: {exc.strerror or exc}") from None
        self.sock.settimeout(0.1)
        self.host, self.port = host, int(self.sock.getsockname()[1])
        self.name = f"udp:{self.host}:{self.port}"
        self.received = 0
        self.bad_lines = 0
        self.state = StalePose(self.name, clock, lost_after_s, first_pose_s, self._seen)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="eccbridge-udp-pose", daemon=True)

    def _seen(self) -> str:
        return f"{self.received} poses received, {self.bad_lines} lines not understood"

    def start(self) -> UdpPoseSource:
        """Start receiving (returns self)."""
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data, _ = self.sock.recvfrom(MAX_DATAGRAM)
            except TimeoutError:
                continue
            except OSError:
                return
            for line in data.decode("utf-8", "replace").splitlines():
                if not line.strip():
                    continue
                got = parse_line(line)
                if got is None:
                    self.bad_lines += 1
                    continue
                _, x, y, theta = got
                self.received += 1
                self.state.publish(Pose(self.state.clock(), x, y, theta))

    def __call__(self, sample: Sample | None) -> Pose | None:
        """The newest pose (the control loop's :data:`~eccbridge.control.loop.PoseSource`)."""
        return self.state.check()

    def close(self) -> None:
        """Stop receiving and close the socket (idempotent)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(1.0)
        self.sock.close()

    def summary(self) -> str:
        """One line for the end of a run."""
        return f"{self.name}: {self._seen()}"
