"""Conformance of the settings kept on the device (docs/protocol.md 3.2) on every backend.

Each test leaves the device with the record it found (a real board keeps its owner's settings):
:func:`keep` restores it. The record's checks are the spec's, written here afresh.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator

import pytest
from raw_client import RawClient

from eccbridge import protocol as p

E = p.ErrorCode


def get(client: RawClient, seq: int | None = None) -> p.Settings:
    seq = client.send(p.GetSettings(), seq)
    frame = client.wait_for(
        lambda f: isinstance(f.msg, p.Settings) and f.msg.cmd_seq == seq, 1.0, keepalive=False
    )
    assert frame is not None, "no SETTINGS answering GET_SETTINGS"
    assert isinstance(frame.msg, p.Settings)
    return frame.msg


def put(client: RawClient, record: p.SetSettings) -> None:
    """SET_SETTINGS accepted, then stored (EVENT(SETTINGS_SAVED))."""
    mark = client.mark()
    assert client.ack(record).value == 0
    assert client.event(p.EventCode.SETTINGS_SAVED, 3.0, since=mark) is not None


@pytest.fixture
def original(client: RawClient) -> Iterator[p.SetSettings]:
    """The record the device had; put back (and stored) after the test."""
    record = get(client).record()
    yield record
    client.keepalive_s = 0.1
    if get(client).record() != record:
        put(client, record)


def test_settings_are_a_capability_and_reported_in_the_handshake(client: RawClient) -> None:
    reply = client.hello()
    assert reply.capabilities & p.Capability.SETTINGS
    assert reply.settings in set(p.SettingsStatus)
    record = get(client).record()
    assert (reply.counts_per_rev, reply.watchdog_ms) == (record.counts_per_rev, 500)


def test_get_is_answered_with_the_record_in_force(client: RawClient) -> None:
    s = get(client, seq=777)
    assert s.cmd_seq == 777
    r = s.record()
    assert r.counts_per_rev >= 4 and 50 <= r.watchdog_ms <= 10000
    assert {r.enc0_reverse, r.enc1_reverse, r.motor0_reverse, r.motor1_reverse} <= {0, 1}
    assert all(math.isfinite(g) and g >= 0 for g in r[7:15])
    assert len(r.name) == p.NAME_BYTES
    # Outside the answer memory: the same seq again is answered again, with SETTINGS.
    assert get(client, seq=777).record() == r


def test_set_puts_the_record_in_force_and_stores_it(
    client: RawClient, original: p.SetSettings
) -> None:
    changed = original._replace(
        counts_per_rev=original.counts_per_rev + 4, watchdog_ms=1200, kp1=0.25, name=b"conformance"
    )
    put(client, changed)
    assert get(client).record() == p.decode(p.encode(changed, 0)).msg  # f32 on the wire
    reply = client.hello()
    assert (reply.counts_per_rev, reply.watchdog_ms, reply.settings) == (
        changed.counts_per_rev, 1200, p.SettingsStatus.STORED,
    )  # fmt: skip


BAD = [
    ("counts_per_rev", 3, 0),
    ("enc0_reverse", 2, 1),
    ("motor1_reverse", 7, 4),
    ("watchdog_ms", 49, 5),
    ("watchdog_ms", 10001, 5),
    ("telemetry_hz", 60000, 6),
    ("kp0", -0.5, 7),
    ("ki0", math.nan, 8),
    ("kff1", math.inf, 14),
    ("name", b"tab\there", 15),
    ("name", b"ab\x00cd", 15),
]


def test_a_bad_record_is_refused_with_the_field(client: RawClient, original: p.SetSettings) -> None:
    for name, value, field in BAD:
        nack = client.nack(original._replace(**{name: value}))
        assert (nack.error, nack.detail) == (E.E_OUT_OF_RANGE, field), name
    assert get(client).record() == original


def test_set_stops_both_wheels(client: RawClient, original: p.SetSettings) -> None:
    client.ack(p.SetTelemetry(100, 0))
    client.ack(p.SetDuty(3, 0.4, -0.4))
    assert client.messages(p.Telemetry, 1.0, 3)[-1].mode0 == p.WheelMode.DUTY
    put(client, original._replace(kd0=0.0 if original.kd0 else 0.001))
    tel = client.messages(p.Telemetry, 1.0, 3)[-1]
    assert (tel.mode0, tel.mode1, tel.duty0_q15, tel.duty1_q15) == (0, 0, 0, 0)


def spin(client: RawClient) -> tuple[float, int]:
    """Wheel 0 pushed at half duty for 0.5 s (it swings up but not over the top, the paper's
    motor: gentle for the body), then stopped: the speed estimate per count of motion (rad/s per
    count moved in 16 ticks, from telemetry every 16 ticks: the estimate's window) and the counts
    moved over the first 0.1 s (its sign is the direction the duty turns the wheel)."""
    assert client.ack(p.SetTelemetry(63, 0)).value == 62  # every 16th tick
    client.ack(p.SetDuty(1, 0.5, 0.0))
    tel = client.messages(p.Telemetry, 3.0, 32)  # generous for a real-time device under load
    client.ack(p.Stop())
    client.messages(p.Telemetry, 3.0, 20)  # swinging out
    pairs = [
        (b.w0_rad_s, b.enc0 - a.enc0)
        for a, b in itertools.pairwise(tel)
        if b.tel_seq == a.tel_seq + 1 and b.enc0 != a.enc0
    ]
    assert len(pairs) >= 5, f"{len(tel)} telemetry frames, {len(pairs)} usable"
    ratio = sum(w * d for w, d in pairs) / sum(d * d for _, d in pairs)
    return ratio, tel[6].enc0 - tel[0].enc0


def test_counts_per_rev_and_polarity_take_effect(
    client: RawClient, original: p.SetSettings
) -> None:
    base = original._replace(enc0_reverse=0, motor0_reverse=0)
    put(client, base)
    per_count, moved = spin(client)
    assert per_count > 0 and moved > 0
    # Half the counts per turn: each count is twice the angle, twice the speed.
    put(client, base._replace(counts_per_rev=base.counts_per_rev // 2))
    assert spin(client)[0] == pytest.approx(2 * per_count, rel=0.02)
    # The encoder reversed: the same duty counts backwards.
    put(client, base._replace(enc0_reverse=1))
    assert spin(client)[1] < 0
    # Motor and encoder reversed: the wheel turns the other way, and still counts forward.
    put(client, base._replace(enc0_reverse=1, motor0_reverse=1))
    assert spin(client)[1] > 0


def test_reset_gives_the_defaults(client: RawClient, original: p.SetSettings) -> None:
    mark = client.mark()
    client.ack(p.ResetSettings())
    assert client.event(p.EventCode.SETTINGS_SAVED, 3.0, since=mark) is not None
    defaults = get(client).record()
    assert defaults.name == bytes(p.NAME_BYTES) and defaults.telemetry_hz == 0
    assert client.hello().counts_per_rev == defaults.counts_per_rev


def test_a_reset_board_boots_with_the_stored_record(
    client: RawClient, original: p.SetSettings
) -> None:
    port = client.port
    if not hasattr(port, "link"):
        pytest.skip("only a sim:// port resets the board from DTR in-process")
    put(client, original._replace(watchdog_ms=900, telemetry_hz=25))
    mark = client.mark()
    port.dtr = False
    port.dtr = True  # the Arduino's auto-reset
    assert client.event(p.EventCode.BOOT, 2.0, since=mark) is not None
    reply = client.hello()
    assert (reply.settings, reply.watchdog_ms) == (p.SettingsStatus.STORED, 900)
    assert len(client.messages(p.Telemetry, 1.0, 10)) == 10  # the boot rate, unasked
