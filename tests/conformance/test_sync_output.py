"""Conformance of the sync output (docs/protocol.md 3.1) on every backend.

The pattern is checked against the host's own reading of the spec
(:func:`eccbridge.protocol.sync.sync_intervals`), the edge times against the device's telemetry
clock, so the same test holds for the virtual device, the firmware in simavr and a real board.
"""

from __future__ import annotations

import pytest
from backends import Backend
from raw_client import RawClient

from eccbridge import protocol as p
from eccbridge.protocol.sync import edge_level, sync_intervals

TICK_US = 1000  # every backend runs its control loop at 1 kHz


def edges_for(client: RawClient, seconds: float) -> list[p.Event]:
    """The EVENT(SYNC_EDGE)s arriving within ``seconds`` (keeping the link alive)."""
    out: list[p.Event] = []
    deadline = client.clock() + seconds
    while True:
        frame = client.wait_for(
            lambda f: isinstance(f.msg, p.Event) and f.msg.event == p.EventCode.SYNC_EDGE,
            deadline - client.clock(),
        )
        if frame is None:
            return out
        assert isinstance(frame.msg, p.Event)
        out.append(frame.msg)


def level_at(edges: list[p.Event], t_us: int) -> bool | None:
    """The output's level at tick ``t_us`` from the edges (None before the first)."""
    last = None
    for ev in edges:
        if ev.t_us <= t_us:
            last = edge_level(ev.detail)
    return last


def test_sync_output_is_a_capability(client: RawClient) -> None:
    assert client.hello().capabilities & p.Capability.SYNC_OUTPUT


def test_pattern_follows_the_seed_and_every_edge_is_reported(client: RawClient) -> None:
    client.ack(p.SetTelemetry(100, 0))
    client.messages(p.Telemetry, 1.0, 2)
    seed = 0x5EED
    mark = client.mark()
    seq = client.send(p.SetSync(1, seed))
    ack = client.answer(seq, p.MsgType.SET_SYNC)
    assert isinstance(ack.msg, p.Ack)
    edges = edges_for(client, 1.6)
    assert len(edges) >= 10
    numbers = [ev.detail for ev in edges]
    assert numbers == [(numbers[0] + k) & 0xFFFF for k in range(len(edges))]
    assert edge_level(numbers[0]), "the first edge after enabling switches the output on"
    expected = sync_intervals(seed, len(edges) - 1)
    for k, interval in enumerate(expected, start=1):
        dt = (edges[k].t_us - edges[k - 1].t_us) & 0xFFFF_FFFF
        assert abs(dt - interval * TICK_US) < TICK_US / 2, (k, dt, interval)
    # The first edge two ticks after the command arrived: the command came between the telemetry
    # ticks just before and just after its ACK in the device's transmit stream.
    at = client.log.index(ack)
    lo = [f.msg.t_us for f in client.log[:at] if isinstance(f.msg, p.Telemetry)][-1]
    hi = next(f.msg.t_us for f in client.log[at:] if isinstance(f.msg, p.Telemetry))
    assert lo + 2 * TICK_US <= edges[0].t_us <= hi + 2 * TICK_US, (lo, edges[0].t_us, hi)
    tel = [f.msg for f in client.log[mark:] if isinstance(f.msg, p.Telemetry)]
    # TELEMETRY's SYNC_LED flag is the level the edges imply, tick by tick.
    checked = 0
    for t in tel:
        if edges[0].t_us <= t.t_us <= edges[-1].t_us:
            assert bool(t.flags & p.TelemetryFlag.SYNC_LED) == level_at(edges, t.t_us), t.t_us
            checked += 1
    assert checked >= 100


def test_disabling_turns_it_off_and_quiet(client: RawClient) -> None:
    client.ack(p.SetTelemetry(100, 0))
    client.ack(p.SetSync(1, 77))
    edges = edges_for(client, 0.5)
    assert edges
    client.ack(p.SetSync(0, 0))
    after = edges_for(client, 0.6)
    assert len(after) <= 1, "at most the edge that switches it off"
    if after:
        assert not edge_level(after[0].detail)
        assert after[0].detail == (edges[-1].detail + 1) & 0xFFFF
    tel = client.messages(p.Telemetry, 0.5, 10)
    assert len(tel) == 10 and not any(t.flags & p.TelemetryFlag.SYNC_LED for t in tel)


def test_it_runs_through_estop_and_stop(client: RawClient) -> None:
    client.ack(p.SetSync(1, 3))
    edges_for(client, 0.2)
    client.ack(p.Estop())
    client.ack(p.Stop())
    during = edges_for(client, 0.8)
    client.ack(p.ClearEstop())
    assert len(during) >= 4


def test_a_bad_enable_is_refused(client: RawClient) -> None:
    nack = client.nack(p.SetSync(2, 0))
    assert (nack.error, nack.detail) == (p.ErrorCode.E_OUT_OF_RANGE, 0)
    assert edges_for(client, 0.3) == []


def test_ground_truth_reports_the_led(client: RawClient, backend: Backend) -> None:
    if not backend.virtual:
        pytest.skip("GROUND_TRUTH is a simulated device's")
    client.ack(p.SetTelemetry(100, 1))
    client.ack(p.SetSync(1, 11))
    pairs: list[tuple[p.Telemetry, p.GroundTruth]] = []
    last: p.Telemetry | None = None
    deadline = client.clock() + 1.0
    while client.clock() < deadline:
        frame = client.wait_for(
            lambda f: isinstance(f.msg, p.Telemetry | p.GroundTruth), deadline - client.clock()
        )
        if frame is None:
            break
        if isinstance(frame.msg, p.Telemetry):
            last = frame.msg
        elif isinstance(frame.msg, p.GroundTruth) and last and last.t_us == frame.msg.t_us:
            pairs.append((last, frame.msg))
    assert len(pairs) >= 50
    assert {gt.sync_led for _, gt in pairs} == {0, 1}
    for tel, gt in pairs:
        assert gt.sync_led == bool(tel.flags & p.TelemetryFlag.SYNC_LED)
