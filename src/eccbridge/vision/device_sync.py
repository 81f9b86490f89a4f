"""The device's sync output (docs/protocol.md 3.1) recorded as the sync file a tracker fits against.

A device with the ``SYNC_OUTPUT`` capability switches an LED in the camera's view and reports
every switch as ``EVENT(SYNC_EDGE)``: the device time (``t_us``, the telemetry's clock) and the
edge's number (even: on, odd: off). :class:`SyncEdgeLog` listens to the rig's events and samples
and puts each edge on the run CSV's time axis (``Sample.t_s``, seconds since the session's first
telemetry frame), so that ``eccbridge track VIDEO --run RUN.csv`` finds the video's switches on
the run's own clock. The file (``RUN.sync.csv``) has a row ``t_s,lit`` per edge, after one for
the state before the first; an edge whose EVENT was lost leaves a gap in the numbers, which the
file shows as two rows of the same level (the tracker then matches the others by their levels).
"""

from __future__ import annotations

import contextlib
import itertools
import random
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from eccbridge import protocol as p
from eccbridge.errors import EccbridgeError, UsageError
from eccbridge.protocol.sync import edge_level

if TYPE_CHECKING:
    from eccbridge.rig import Rig, Sample

_WRAP = 1 << 32
_NUMBERS = 1 << 16
_RESTART = 4096


def _us_after(t_us: int, ref_us: int) -> int:
    """``t_us - ref_us`` on the wrapping 32-bit microsecond clock (either sign)."""
    return (t_us - ref_us + _WRAP // 2) % _WRAP - _WRAP // 2


@dataclass
class SyncEdgeLog:
    """The device's sync edges as they arrive, on the run's time axis.

    Register :meth:`on_sample` as a rig listener and :meth:`on_event` as an event listener (both
    run on the rig's reader thread, in the order the frames came). An edge reported before the
    first telemetry sample waits for it to be placed.
    """

    edges: list[tuple[float, int]] = field(default_factory=list)
    """(t_s on the run's axis, the edge's number)."""
    _ref: tuple[int, float] | None = None
    _early: list[p.Event] = field(default_factory=list)

    def on_sample(self, sample: Sample) -> None:
        """The latest telemetry time (device ``t_us`` and the run's ``t_s``) places the edges."""
        first = self._ref is None
        self._ref = (sample.telemetry.t_us, sample.t_s)
        if first:
            for ev in self._early:
                self._place(ev)
            self._early.clear()

    def on_event(self, ev: p.Event) -> None:
        """Keep an ``EVENT(SYNC_EDGE)``. After a ``BOOT`` (a reconnected run) the device's clock
        restarts: its edges wait for its next sample to be placed."""
        if ev.event == p.EventCode.BOOT:
            self._ref = None
        if ev.event != p.EventCode.SYNC_EDGE:
            return
        if self._ref is None:
            self._early.append(ev)
        else:
            self._place(ev)

    def _place(self, ev: p.Event) -> None:
        assert self._ref is not None
        ref_us, ref_s = self._ref
        self.edges.append((ref_s + _us_after(ev.t_us, ref_us) / 1e6, ev.detail))

    @property
    def lost(self) -> int:
        """Edges whose EVENT never came (gaps in the numbers; a jump of thousands is the device
        rebooting, its numbers starting again from 0)."""
        numbers = [n for _, n in self.edges]
        gaps = ((b - a - 1) % _NUMBERS for a, b in itertools.pairwise(numbers))
        return sum(g for g in gaps if g < _RESTART)

    def rows(self) -> list[tuple[float, bool]]:
        """The sync file's rows: the state before the first edge (from 1 s before it, or the
        run's start), then ``(t_s, level after)`` for every edge."""
        if not self.edges:
            return []
        t0, n0 = self.edges[0]
        return [(min(0.0, t0 - 1.0), not edge_level(n0))] + [
            (t, edge_level(n)) for t, n in self.edges
        ]

    def write(self, path: Path) -> None:
        """Write the sync file (``t_s,lit``), the format ``eccbridge track --sync`` reads."""
        lines = ["t_s,lit", *(f"{t:.6f},{int(lit)}" for t, lit in self.rows())]
        try:
            path.write_text("\n".join(lines) + "\n", encoding="ascii")
        except OSError as exc:
            raise UsageError(f"cannot write {path}: {exc.strerror or exc}") from None

    def summary(self, path: Path | None) -> str:
        """One line: how many edges, lost ones, where they went."""
        where = f" in {path}" if path is not None else ""
        return f"sync output: {len(self.edges)} edges ({self.lost} lost){where}"


def sync_path_for(csv_path: Path) -> Path:
    """Where a run's sync file goes: ``RUN.sync.csv`` beside ``RUN.csv``."""
    return csv_path.with_suffix(".sync.csv")


@contextlib.contextmanager
def device_sync(rig: Rig, seed: int | None = None) -> Iterator[SyncEdgeLog | None]:
    """The sync output on while the block runs, its edges recorded (None: the device has no
    ``SYNC_OUTPUT``, and nothing is sent). ``seed`` (1..65535; random if None) picks the pattern.
    On the way out the output is switched off again (if the link still stands)."""
    if rig.info is None or not rig.info.has(p.Capability.SYNC_OUTPUT):
        yield None
        return
    log = SyncEdgeLog()
    rig.add_listener(log.on_sample)
    rig.add_event_listener(log.on_event)
    try:
        rig.set_sync(True, seed if seed is not None else random.randint(1, 0xFFFF))
        yield log
    finally:
        with contextlib.suppress(EccbridgeError):  # a lost link: the block's error is the one
            rig.set_sync(False)
        rig.remove_listener(log.on_sample)
        rig.remove_event_listener(log.on_event)
