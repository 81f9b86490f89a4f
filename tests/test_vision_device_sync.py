"""The device's sync edges (EVENT(SYNC_EDGE), docs/protocol.md 3.1) on the run CSV's time axis.

:class:`~eccbridge.vision.device_sync.SyncEdgeLog` is fed frames as the rig's reader thread
would: each edge is placed by the telemetry sample before it, across the 32-bit microsecond
clock's wrap; one that came before any sample waits for the first; a lost one shows as a gap in
the numbers and two rows of one level; a reboot neither misplaces edges nor counts as a loss.
The end-to-end tests (a video of the device's pattern fitted against these files) are in
test_vision_tracking.py and test_vision_live.py.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from eccbridge import protocol as p
from eccbridge.errors import UsageError
from eccbridge.rig import Sample
from eccbridge.vision.device_sync import SyncEdgeLog, sync_path_for
from eccbridge.vision.sync import LedPattern


def sample(t_s: float, t_us: int) -> Sample:
    tel = p.Telemetry(t_us, 0, 0, 0, 0.0, 0.0, 0.0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    return Sample(t_s, 0, tel)


def edge(t_us: int, number: int) -> p.Event:
    return p.Event(t_us, p.EventCode.SYNC_EDGE, 0, number)


def test_edges_go_on_the_run_time_axis_across_the_clock_wrap() -> None:
    log = SyncEdgeLog()
    near_wrap = (1 << 32) - 30_000  # 30 ms before the microsecond counter wraps
    log.on_event(edge(near_wrap - 2_000, 7))  # before any telemetry: waits for the first sample
    log.on_sample(sample(0.0, near_wrap))
    log.on_event(p.Event(near_wrap, p.EventCode.PROFILE_DONE, 0, 0))  # not a sync edge
    log.on_event(edge(near_wrap + 10_000, 8))
    log.on_sample(sample(0.05, (near_wrap + 50_000) % (1 << 32)))  # the clock wrapped
    log.on_event(edge((near_wrap + 120_000) % (1 << 32), 9))
    assert [n for _, n in log.edges] == [7, 8, 9]
    assert [round(t, 6) for t, _ in log.edges] == [-0.002, 0.01, 0.12]
    assert log.lost == 0
    # edge 7 is odd (off after it): the state before it was on; then on, off
    rows = [(round(t, 6), lit) for t, lit in log.rows()]
    assert rows == [(-1.002, True), (-0.002, False), (0.01, True), (0.12, False)]


def test_a_lost_edge_is_counted_and_the_file_keeps_the_levels(tmp_path: Path) -> None:
    log = SyncEdgeLog()
    log.on_sample(sample(0.0, 1_000_000))
    for t_ms, n in ((100, 0), (160, 1), (300, 3), (380, 4)):  # edge 2 (on) never arrived
        log.on_event(edge(1_000_000 + 1000 * t_ms, n))
    assert log.lost == 1
    path = sync_path_for(tmp_path / "run.csv")
    assert path.name == "run.sync.csv"
    log.write(path)
    assert path.read_text().splitlines() == [
        "t_s,lit",
        "-0.900000,0",
        "0.100000,1",
        "0.160000,0",
        "0.300000,0",
        "0.380000,1",
    ]
    assert log.summary(path) == f"sync output: 4 edges (1 lost) in {path}"
    # the tracker's pattern takes the levels as given, not alternating from the first
    pattern = LedPattern((0.1, 0.16, 0.3, 0.38), False, (True, False, False, True))
    assert [pattern.lit_after(i) for i in range(4)] == [True, False, False, True]
    with pytest.raises(ValueError, match="one level per switch"):
        LedPattern((0.1, 0.2), False, (True,))
    with pytest.raises(UsageError, match="cannot write"):
        log.write(tmp_path / "no" / "such" / "dir.sync.csv")


def test_a_reboot_restarts_the_numbers_without_misplacing_edges() -> None:
    log = SyncEdgeLog()
    log.on_sample(sample(0.0, 5_000_000))
    log.on_event(edge(5_100_000, 40))
    log.on_event(p.Event(0, p.EventCode.BOOT, 0, 0))  # the board reset: its clock restarts
    log.on_event(edge(300_000, 0))  # before the new session's first sample
    log.on_sample(sample(2.0, 200_000))
    assert [(round(t, 6), n) for t, n in log.edges] == [(0.1, 40), (2.1, 0)]
    assert log.lost == 0


def test_no_edges_no_rows() -> None:
    assert SyncEdgeLog().rows() == []
