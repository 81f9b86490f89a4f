"""The body's true pose behind an in-process ``sim://`` port, as a pose source.

The firmware in simavr sends no ground truth; the harness holds the body. :class:`HarnessRigs`
records the links the rig client opens (so the body behind each rig can be reached) and opens
rigs whose pose source reads that body when a sample arrives, keeping every pose it returned.
Used by ``test_firmware_steer.py`` and ``benchmarks/measure_steering.py``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import eccbridge.rig.client as rig_client
from eccbridge.control.loop import Pose
from eccbridge.rig import Rig, Sample

PoseFn = Callable[[Sample | None], Pose | None]


class HarnessRigs:
    """Open rigs with a pose source on the body behind them (module notes)."""

    def __init__(self, patch: Callable[[Any, str, Any], None]) -> None:
        """``patch(module, name, value)`` replaces the client's ``open_port`` (pytest's
        ``monkeypatch.setattr``, or plain ``setattr`` in a script)."""
        self.links: list[Any] = []
        self.rigs: list[Rig] = []
        real_open = rig_client.open_port

        def recording_open(port: str, baud: int = rig_client.DEFAULT_BAUD) -> Any:
            opened = real_open(port, baud)
            self.links.append(opened.link)
            return opened

        patch(rig_client, "open_port", recording_open)

    def open(self, url: str) -> tuple[Rig, PoseFn, list[Pose]]:
        """The rig, its pose source (the body's truth) and the list of poses it gave."""
        rig = Rig.open(url)
        self.rigs.append(rig)
        body = self.links[-1].device.body
        seen: list[Pose] = []

        def pose(sample: Sample | None) -> Pose | None:
            if sample is None:
                return None
            g = body.truth()
            p = Pose(sample.t_s, g.x_m, g.y_m, g.theta_rad, g.vx_m_s, g.contact == 0)
            seen.append(p)
            return p

        return rig, pose, seen

    def close(self) -> None:
        """Close every rig opened here."""
        for rig in self.rigs:
            rig.close()
