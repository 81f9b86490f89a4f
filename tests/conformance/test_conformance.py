"""Protocol conformance (docs/protocol.md), written against any backend, not the virtual device.

Each test runs against every backend of ``backends.selected()``: the ``sim://`` URL in lockstep,
``eccbridge sim`` on a pseudo-terminal, and later the firmware in simavr or a real board. Timing
checks use the device's own timestamps (``t_us`` of TELEMETRY and EVENT), bracketed by the
telemetry frames around an answer, so they hold on a real-time backend as on a lockstep one.
"""

from __future__ import annotations

import itertools
import math
import random

import pytest
from backends import Backend
from raw_client import RawClient

from eccbridge import protocol as p

E = p.ErrorCode
TAU = 2.0 * math.pi
NAN = math.nan
INF = math.inf


def q15(duty: float) -> int:
    return int(duty * 32767.0 + (0.5 if duty >= 0 else -0.5))


def bracket(client: RawClient, seq: int, type_: int) -> tuple[int, int]:
    """Device-time bounds of when command ``seq`` was received: the t_us of the telemetry frames
    just before and just after its answer in the device's (FIFO) transmit stream."""
    frame = client.answer(seq, type_)
    idx = client.log.index(frame)
    before = [f.msg.t_us for f in client.log[:idx] if isinstance(f.msg, p.Telemetry)]
    assert before, "telemetry must run before the bracketed command"
    after = client.telemetry(1.0)
    return before[-1], after.t_us


def telemetry_on(client: RawClient, rate_hz: int = 100) -> None:
    client.ack(p.SetTelemetry(rate_hz, 0))
    client.messages(p.Telemetry, 1.0, 2)


# ---------------------------------------------------------------------------------- handshake


def test_handshake_fields(client: RawClient, backend: Backend) -> None:
    seq = client.send(p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH), seq=4242)
    r = client.answer(seq, p.MsgType.HELLO).msg
    assert isinstance(r, p.HelloReply)
    assert r.hello_seq == 4242
    assert r.protocol_version == p.PROTOCOL_VERSION
    assert r.schema_hash == p.SCHEMA_HASH
    assert r.n_wheels == 2
    assert 2 <= r.max_profile_points <= 255
    assert r.counts_per_rev >= 4
    assert r.control_rate_hz > 0
    assert r.max_telemetry_hz == min(r.control_rate_hz, r.baud * 8 // 5600)
    assert r.watchdog_ms == 500
    assert r.board in (p.Board.UNO, p.Board.MEGA2560, p.Board.VIRTUAL)
    assert r.capabilities & ~sum(p.Capability) == 0
    assert (r.board == p.Board.VIRTUAL) == backend.virtual


def test_hello_is_answered_whatever_the_versions(client: RawClient) -> None:
    r = client.hello(version=77, schema=0x12345678)
    assert r.protocol_version == p.PROTOCOL_VERSION
    assert r.schema_hash == p.SCHEMA_HASH


def test_boot_event_comes_first(backend: Backend) -> None:
    if backend.shared:
        pytest.skip("the device booted before this test opened the port")
    port = backend.open()
    try:
        c = RawClient(port, lambda: backend.clock(port))
        ev = c.wait_for(lambda f: True, 2.0, keepalive=False)
        assert ev is not None and isinstance(ev.msg, p.Event)
        assert ev.msg.event == p.EventCode.BOOT
        assert ev.seq == 0  # the device's transmit counter starts at 0
    finally:
        port.close()


def test_watchdog_setting_is_reported(client: RawClient) -> None:
    client.ack(p.SetWatchdog(1234))
    assert client.hello().watchdog_ms == 1234


# ---------------------------------------------------------------------------------- ACK/NACK


def test_every_command_is_acknowledged(client: RawClient) -> None:
    hello = client.hello()
    assert client.ack(p.Heartbeat()).value == 0
    assert client.ack(p.SetDuty(3, 0.0, 0.0)).value == 0
    assert client.ack(p.SetSpeed(3, 0.0, 0.0)).value == 0
    assert client.ack(p.Stop()).value == 0
    assert client.ack(p.SetPid(3, 0.1, 1.0, 0.0, 0.058)).value == 0
    assert client.ack(p.SetTelemetry(0, 0)).value == 0
    assert client.ack(p.ResetEncoders(3)).value == 0
    assert client.ack(p.SetWatchdog(500)).value == 0
    begin = p.ProfileBegin(0, p.ProfileKind.DUTY_TIME, 2, 0, 0.0)
    assert client.ack(begin).value == hello.max_profile_points
    assert client.ack(p.profile_data(0, 0, [(0.0, 0.0), (0.01, 0.0)])).value == 2
    assert client.ack(p.ProfileStart(1)).value == 0
    assert client.ack(p.Estop()).value == 0
    assert client.ack(p.ClearEstop()).value == 0
    assert client.ack(p.Stop()).value == 0


def test_answers_carry_the_command_seq_and_type(client: RawClient) -> None:
    for seq in (0, 1, 0x7FFF, 0xFFFF):
        ans = client.command(p.Heartbeat(), seq=seq)
        assert isinstance(ans, p.Ack)
        assert (ans.cmd_seq, ans.cmd_type) == (seq, p.MsgType.HEARTBEAT)


BAD_WHEEL = [
    p.SetDuty(0, 0.0, 0.0),
    p.SetDuty(4, 0.0, 0.0),
    p.SetSpeed(0x83, 0.0, 0.0),
    p.SetPid(0, 0.1, 0.1, 0.0, 0.0),
    p.ResetEncoders(0),
    p.ResetEncoders(0xFF),
    p.ProfileStart(0),
    p.ProfileStart(8),
    p.ProfileBegin(2, 0, 2, 0, 0.0),
    p.profile_data(5, 0, [(0.0, 0.0)]),
]


@pytest.mark.parametrize("msg", BAD_WHEEL, ids=lambda m: type(m).__name__)
def test_bad_wheel_is_refused(client: RawClient, msg: p.Message) -> None:
    nack = client.nack(msg)
    assert nack.error == E.E_BAD_WHEEL


OUT_OF_RANGE = [
    (p.SetDuty(1, 1.5, 0.0), 1),
    (p.SetDuty(3, 0.0, -1.01), 2),
    (p.SetDuty(1, NAN, 0.0), 1),
    (p.SetDuty(2, 0.0, INF), 2),
    (p.SetSpeed(1, 1e6, 0.0), 1),
    (p.SetSpeed(3, 0.0, -INF), 2),
    (p.SetSpeed(1, NAN, 0.0), 1),
    (p.SetPid(1, -0.1, 0.0, 0.0, 0.0), 1),
    (p.SetPid(2, 0.1, NAN, 0.0, 0.0), 2),
    (p.SetPid(3, 0.1, 0.1, INF, 0.0), 3),
    (p.SetPid(1, 0.1, 0.1, 0.0, -1.0), 4),
    (p.SetWatchdog(49), 0),
    (p.SetWatchdog(10001), 0),
]


@pytest.mark.parametrize(("msg", "field"), OUT_OF_RANGE, ids=lambda v: repr(v)[:40])
def test_out_of_range_is_refused_with_the_field(
    client: RawClient, msg: p.Message, field: int
) -> None:
    nack = client.nack(msg)
    assert (nack.error, nack.detail) == (E.E_OUT_OF_RANGE, field)


def test_values_of_unselected_wheels_are_ignored(client: RawClient) -> None:
    client.ack(p.SetDuty(2, NAN, 0.0))
    client.ack(p.SetSpeed(1, 0.0, 1e9))
    client.ack(p.Stop())


def test_refused_command_changes_nothing(client: RawClient) -> None:
    telemetry_on(client)
    client.ack(p.SetDuty(1, 0.25, 0.0))
    client.nack(p.SetDuty(3, 0.5, 2.0))  # wheel 1 out of range: wheel 0 keeps 0.25 too
    tel = client.messages(p.Telemetry, 1.0, 3)[-1]
    assert tel.duty0_q15 == q15(0.25)
    assert tel.duty1_q15 == 0


def profile_errors(max_points: int) -> list[tuple[list[p.Message], p.Message, int, int]]:
    dt, sa = p.ProfileKind.DUTY_TIME, p.ProfileKind.SPEED_ANGLE
    begin3 = p.ProfileBegin(0, dt, 3, 0, 0.0)
    return [
        ([], p.ProfileBegin(0, 4, 2, 0, 0.0), E.E_BAD_KIND, 0),
        ([], p.ProfileBegin(0, dt, 0, 0, 0.0), E.E_PROFILE_TOO_LONG, 0),
        ([], p.ProfileBegin(1, dt, max_points + 1, 0, 0.0), E.E_PROFILE_TOO_LONG, 0),
        ([], p.ProfileBegin(0, dt, 2, 4, 0.0), E.E_OUT_OF_RANGE, 3),
        ([], p.ProfileBegin(0, dt, 2, 0, -1.0), E.E_OUT_OF_RANGE, 4),
        ([], p.ProfileBegin(0, dt, 2, 0, NAN), E.E_OUT_OF_RANGE, 4),
        ([], p.ProfileBegin(0, dt, 2, p.ProfileOption.REPEAT, 0.0), E.E_OUT_OF_RANGE, 4),
        ([], p.ProfileBegin(0, sa, 2, 0, 0.0), E.E_OUT_OF_RANGE, 4),
        ([begin3], p.profile_data(0, 0, [(0.1, 0.0)]), E.E_PROFILE_ORDER, 0),
        ([begin3], p.profile_data(0, 0, [(0.0, 0.0), (0.0, 0.1)]), E.E_PROFILE_ORDER, 1),
        ([begin3], p.profile_data(0, 1, [(0.1, 0.0)]), E.E_PROFILE_ORDER, 1),
        ([begin3], p.profile_data(0, 0, [(0, 0), (1, 0), (2, 0), (3, 0)]), E.E_OUT_OF_RANGE, 2),
        ([begin3], p.ProfileData(0, 0, 0, 0, ((0.0, 0.0),) * 6), E.E_OUT_OF_RANGE, 2),
        ([begin3], p.profile_data(0, 0, [(0.0, 0.0), (0.1, 1.5)]), E.E_OUT_OF_RANGE, 7),
        ([begin3], p.profile_data(0, 0, [(0.0, NAN)]), E.E_OUT_OF_RANGE, 5),
        (
            [p.ProfileBegin(0, sa, 2, 0, 1.0)],
            p.profile_data(0, 0, [(0.0, 1.0), (7.0, 1.0)]),
            E.E_PROFILE_ORDER,
            1,
        ),
        (
            [p.ProfileBegin(0, sa, 2, 0, 1.0)],
            p.profile_data(0, 0, [(0.0, 1e6)]),
            E.E_OUT_OF_RANGE,
            5,
        ),
        (
            [begin3, p.profile_data(0, 0, [(0.0, 0.0), (0.1, 0.0)])],
            p.ProfileStart(1),
            E.E_PROFILE_INCOMPLETE,
            2,
        ),
    ]


@pytest.mark.parametrize("case", range(18))
def test_profile_errors(client: RawClient, case: int) -> None:
    hello = client.hello()
    cases = profile_errors(hello.max_profile_points)
    assert len(cases) == 18
    setup, msg, error, detail = cases[case]
    for s in setup:
        client.ack(s)
    nack = client.nack(msg)
    assert (nack.error, nack.detail) == (error, detail)


def test_estop_refuses_motion_only(client: RawClient) -> None:
    client.ack(p.ProfileBegin(0, p.ProfileKind.DUTY_TIME, 1, 0, 0.0))
    client.ack(p.profile_data(0, 0, [(0.0, 0.1)]))
    client.ack(p.Estop())
    for msg in (p.SetDuty(1, 0.1, 0.0), p.SetSpeed(2, 0.0, 1.0), p.ProfileStart(1)):
        assert client.nack(msg).error == E.E_ESTOP_ACTIVE
    client.ack(p.SetPid(1, 0.1, 1.0, 0.0, 0.058))
    client.ack(p.SetTelemetry(10, 0))
    client.ack(p.Stop())
    client.ack(p.ClearEstop())
    client.ack(p.SetDuty(1, 0.0, 0.0))


# ---------------------------------------------------------------------------------- sequence rule


def test_retransmission_is_answered_identically_and_not_applied(client: RawClient) -> None:
    client.keepalive_s = None
    client.ack(p.ProfileBegin(0, p.ProfileKind.DUTY_TIME, 12, 0, 0.0))
    chunk = p.profile_data(0, 0, [(i * 0.01, 0.1) for i in range(6)])
    seq = client.next_seq()
    first = client.command(chunk, seq=seq)
    again = client.command(chunk, seq=seq, flags=p.HeaderFlag.RETRANSMIT)
    assert first == again
    assert isinstance(first, p.Ack) and first.value == 6
    # Had the retransmission been applied, 12 points would be in and this chunk out of order.
    nxt = client.ack(p.profile_data(0, 6, [(0.06 + i * 0.01, 0.1) for i in range(6)]))
    assert nxt.value == 12


def test_retransmitted_nack_is_identical(client: RawClient) -> None:
    client.keepalive_s = None
    seq = client.next_seq()
    first = client.command(p.SetDuty(1, 2.0, 0.0), seq=seq)
    again = client.command(p.SetDuty(1, 2.0, 0.0), seq=seq, flags=p.HeaderFlag.RETRANSMIT)
    assert isinstance(first, p.Nack) and first == again
    assert (first.error, first.detail) == (E.E_OUT_OF_RANGE, 1)


def test_same_seq_other_type_is_a_new_command(client: RawClient) -> None:
    client.keepalive_s = None
    seq = client.next_seq()
    client.command(p.SetDuty(1, 0.0, 0.0), seq=seq)
    ans = client.command(p.SetWatchdog(20000), seq=seq)
    assert isinstance(ans, p.Nack) and ans.cmd_type == p.MsgType.SET_WATCHDOG


def test_hello_clears_the_answer_memory(client: RawClient) -> None:
    client.keepalive_s = None
    client.ack(p.ProfileBegin(1, p.ProfileKind.DUTY_TIME, 6, 0, 0.0))
    chunk = p.profile_data(1, 0, [(i * 0.01, 0.0) for i in range(6)])
    seq = client.next_seq()
    assert client.command(chunk, seq=seq) == p.Ack(seq, p.MsgType.PROFILE_DATA, 0, 6)
    client.hello()
    again = client.command(chunk, seq=seq, flags=p.HeaderFlag.RETRANSMIT)
    assert isinstance(again, p.Nack)  # applied anew: the table is already full
    assert again.error in (E.E_PROFILE_ORDER, E.E_OUT_OF_RANGE)


def test_device_seq_counts_every_frame(client: RawClient) -> None:
    telemetry_on(client, 200)
    for _ in range(3):
        client.ack(p.Heartbeat())
    client.skip_to_end(0.05)
    seqs = [f.seq for f in client.log]
    assert all((b - a) & 0xFFFF == 1 for a, b in zip(seqs[-20:], seqs[-19:], strict=False))


# ---------------------------------------------------------------------------------- telemetry


@pytest.mark.parametrize("rate", [1, 7, 50, 100, 333, 400, 65535])
def test_telemetry_rate_granted(client: RawClient, rate: int) -> None:
    hello = client.hello()
    granted = client.ack(p.SetTelemetry(rate, 0)).value
    control, cap = hello.control_rate_hz, hello.max_telemetry_hz
    n = max(1, (control + rate // 2) // rate, -(-control // cap))
    assert granted == control // n
    assert granted <= cap


def test_telemetry_is_continuous_at_the_granted_rate(client: RawClient, backend: Backend) -> None:
    hello = client.hello()
    granted = client.ack(p.SetTelemetry(100, 0)).value
    frames = client.messages(p.Telemetry, 2.0, 30)
    assert len(frames) == 30
    n = hello.control_rate_hz // granted
    period_us = n * 1_000_000 // hello.control_rate_hz
    # A board's t_us is micros() when the tick started (4 us steps, plus the main loop's jitter
    # around the fixed grid); a simulated device's is the grid itself.
    jitter_us = 0 if backend.virtual else 500
    for a, b in itertools.pairwise(frames):
        assert b.tel_seq == a.tel_seq + 1
        assert abs(((b.t_us - a.t_us) & 0xFFFFFFFF) - period_us) <= 2 * jitter_us
    span = (frames[-1].t_us - frames[0].t_us) & 0xFFFFFFFF
    assert abs(span - 29 * period_us) <= 2 * jitter_us  # on a grid: no drift


def test_telemetry_stops_at_rate_zero(client: RawClient) -> None:
    telemetry_on(client, 200)
    seq = client.send(p.SetTelemetry(0, 0))
    ans = client.answer(seq, p.MsgType.SET_TELEMETRY)
    client.skip_to_end(0.1)
    after = client.log[client.log.index(ans) + 1 :]
    assert not [f for f in after if isinstance(f.msg, p.Telemetry)]


def test_telemetry_reports_commanded_state(client: RawClient) -> None:
    telemetry_on(client)
    client.ack(p.SetDuty(3, 0.5, -0.25))
    tel = client.messages(p.Telemetry, 1.0, 2)[-1]
    assert (tel.duty0_q15, tel.duty1_q15) == (q15(0.5), q15(-0.25))
    assert (tel.mode0, tel.mode1) == (p.WheelMode.DUTY, p.WheelMode.DUTY)
    assert (tel.sp0_rad_s, tel.sp1_rad_s) == (0.0, 0.0)
    client.ack(p.SetSpeed(1, 3.0, 0.0))
    tel = client.messages(p.Telemetry, 1.0, 2)[-1]
    assert tel.mode0 == p.WheelMode.SPEED and tel.sp0_rad_s == pytest.approx(3.0)
    client.ack(p.Stop())
    tel = client.messages(p.Telemetry, 1.0, 2)[-1]
    assert (tel.duty0_q15, tel.duty1_q15, tel.sp0_rad_s) == (0, 0, 0.0)
    assert tel.flags & 0xFF00 == 0  # reserved bits


def test_reset_encoders_zeroes_the_counts(client: RawClient) -> None:
    telemetry_on(client, 20)
    # Not both at full drive: that lifts the planar body off its feet, its model stops, and
    # a device shared with later tests would move no more.
    client.ack(p.SetDuty(3, 0.8, 1.0))
    client.messages(p.Telemetry, 2.0, 10)  # half a second of turning
    client.ack(p.Stop())
    recent: list[p.Telemetry] = []
    for _ in range(100):  # until the eccentrics hang still: 4 frames, 150 ms, same counts
        recent = [*recent[-3:], client.telemetry()]
        if len(recent) == 4 and len({(t.enc0, t.enc1) for t in recent}) == 1:
            break
    else:
        pytest.fail("the wheels never came to rest")
    # The wheels did turn (at least one went over the top), so the reset has something to do.
    assert max(abs(recent[-1].enc0), abs(recent[-1].enc1)) > 100
    client.ack(p.ResetEncoders(3))
    tel = client.messages(p.Telemetry, 1.0, 2)[-1]
    assert abs(tel.enc0) <= 1 and abs(tel.enc1) <= 1


# ---------------------------------------------------------------------------------- safety


def test_watchdog_trips_after_silence(client: RawClient) -> None:
    timeout_ms = 200
    client.ack(p.SetWatchdog(timeout_ms))
    telemetry_on(client, 100)
    client.ack(p.SetDuty(1, 0.3, 0.0))
    client.keepalive_s = None
    seq = client.send(p.Heartbeat())
    lo, hi = bracket(client, seq, p.MsgType.HEARTBEAT)
    ev = client.event(p.EventCode.HOST_TIMEOUT, 2.0, keepalive=False)
    assert ev is not None
    assert lo + timeout_ms * 1000 <= ev.t_us <= hi + timeout_ms * 1000 + 2000
    tel = client.messages(p.Telemetry, 1.0, 2)[-1]
    assert tel.flags & p.TelemetryFlag.HOST_TIMEOUT
    assert tel.duty0_q15 == 0 and tel.mode0 in (p.WheelMode.IDLE, p.WheelMode.DUTY)
    client.keepalive_s = 0.05
    client.ack(p.Heartbeat())  # any valid frame clears the flag; the motors stay off
    tel = client.messages(p.Telemetry, 1.0, 2)[-1]
    assert not tel.flags & p.TelemetryFlag.HOST_TIMEOUT
    assert tel.duty0_q15 == 0
    assert client.event(p.EventCode.HOST_TIMEOUT, 0.1, keepalive=True) is None


def test_estop_latches_until_cleared(client: RawClient) -> None:
    telemetry_on(client)
    client.ack(p.SetDuty(1, 0.5, 0.0))
    assert client.messages(p.Telemetry, 1.0, 2)[-1].duty0_q15 == q15(0.5)
    mark = client.mark()
    client.ack(p.Estop())
    assert client.event(p.EventCode.ESTOP, 1.0, since=mark) is not None
    tel = client.messages(p.Telemetry, 1.0, 2)[-1]
    assert tel.flags & p.TelemetryFlag.ESTOP and tel.duty0_q15 == 0
    assert client.nack(p.SetDuty(1, 0.5, 0.0)).error == E.E_ESTOP_ACTIVE
    client.ack(p.ClearEstop())
    assert client.event(p.EventCode.ESTOP_CLEARED, 1.0) is not None
    tel = client.messages(p.Telemetry, 1.0, 2)[-1]
    assert not tel.flags & p.TelemetryFlag.ESTOP
    assert tel.duty0_q15 == 0  # released, but the motors stay off until commanded
    client.ack(p.SetDuty(1, 0.2, 0.0))
    assert client.messages(p.Telemetry, 1.0, 2)[-1].duty0_q15 == q15(0.2)


def test_estop_may_overtake_an_outstanding_command(client: RawClient) -> None:
    client.keepalive_s = None
    s1 = client.send(p.SetDuty(1, 0.4, 0.0))
    s2 = client.send(p.Estop())
    first = client.answer(s1, p.MsgType.SET_DUTY).msg
    # Both are answered; if the ESTOP latched (in the receive interrupt) before the SET_DUTY was
    # parsed, the SET_DUTY is refused, which is as correct as applying it first.
    assert isinstance(first, p.Ack) or (
        isinstance(first, p.Nack) and first.error == E.E_ESTOP_ACTIVE
    )
    assert isinstance(client.answer(s2, p.MsgType.ESTOP).msg, p.Ack)
    assert client.nack(p.SetDuty(1, 0.4, 0.0)).error == E.E_ESTOP_ACTIVE


def test_estop_aborts_a_running_profile(client: RawClient) -> None:
    upload(client, 0, p.ProfileKind.DUTY_TIME, [(0.0, 0.2), (1.0, 0.2)], p.ProfileOption.REPEAT, 10)
    client.ack(p.ProfileStart(1))
    mark = client.mark()
    client.ack(p.Estop())
    ev = client.event(p.EventCode.PROFILE_ABORTED, 1.0, since=mark)  # may precede the ACK
    assert ev is not None and ev.wheel == 0


# ---------------------------------------------------------------------------------- profiles


def upload(
    client: RawClient,
    wheel: int,
    kind: int,
    points: list[tuple[float, float]],
    options: int = 0,
    duration_s: float = 0.0,
) -> None:
    client.ack(p.ProfileBegin(wheel, kind, len(points), options, duration_s))
    for i in range(0, len(points), 6):
        ans = client.ack(p.profile_data(wheel, i, points[i : i + 6]))
        assert ans.value == min(len(points), i + 6)


def test_full_table_uploads_in_chunks(client: RawClient) -> None:
    n = client.hello().max_profile_points
    upload(client, 1, p.ProfileKind.SPEED_TIME, [(i * 0.01, 1.0) for i in range(n)])
    client.ack(p.ProfileStart(2))
    client.ack(p.Stop())


def test_profile_runs_to_done(client: RawClient) -> None:
    telemetry_on(client, 100)
    points = [(0.0, 0.2), (0.05, 0.4), (0.1, 0.0)]
    upload(client, 0, p.ProfileKind.DUTY_TIME, points)
    seq = client.send(p.ProfileStart(1))
    lo, hi = bracket(client, seq, p.MsgType.PROFILE_START)
    ev = client.event(p.EventCode.PROFILE_DONE, 2.0)
    assert ev is not None and ev.wheel == 0
    assert lo + 100_000 <= ev.t_us <= hi + 102_000
    running = [
        f.msg
        for f in client.log
        if isinstance(f.msg, p.Telemetry) and hi <= f.msg.t_us < ev.t_us - 1000
    ]
    assert running and all(t.mode0 == p.WheelMode.PROFILE for t in running)
    assert all(t.flags & p.TelemetryFlag.PROFILE_RUNNING for t in running)
    after = client.messages(p.Telemetry, 1.0, 2)[-1]
    assert after.mode0 == p.WheelMode.IDLE and after.duty0_q15 == 0
    assert not after.flags & p.TelemetryFlag.PROFILE_RUNNING


def test_profile_hold_keeps_the_last_value(client: RawClient) -> None:
    telemetry_on(client, 100)
    upload(client, 1, p.ProfileKind.DUTY_TIME, [(0.0, 0.1), (0.05, 0.3)], p.ProfileOption.HOLD)
    client.ack(p.ProfileStart(2))
    ev = client.event(p.EventCode.PROFILE_DONE, 2.0)
    assert ev is not None and ev.wheel == 1
    tel = client.messages(p.Telemetry, 1.0, 2)[-1]
    assert tel.mode1 == p.WheelMode.DUTY and tel.duty1_q15 == q15(0.3)


def test_profiles_start_at_the_same_tick(client: RawClient) -> None:
    pts = [(0.0, 0.1), (0.04, 0.1)]
    upload(client, 0, p.ProfileKind.DUTY_TIME, pts)
    upload(client, 1, p.ProfileKind.DUTY_TIME, pts)
    client.ack(p.ProfileStart(3))
    done = client.messages(p.Event, 2.0, 2)
    assert [e.event for e in done] == [p.EventCode.PROFILE_DONE] * 2
    assert {e.wheel for e in done} == {0, 1}
    assert done[0].t_us == done[1].t_us


def test_command_aborts_a_profile(client: RawClient) -> None:
    upload(client, 0, p.ProfileKind.DUTY_TIME, [(0.0, 0.2), (0.5, 0.2)], p.ProfileOption.REPEAT, 5)
    client.ack(p.ProfileStart(1))
    client.ack(p.SetDuty(1, 0.0, 0.0))
    ev = client.event(p.EventCode.PROFILE_ABORTED, 1.0)
    assert ev is not None and ev.wheel == 0


def test_angle_profile_runs_for_its_duration(client: RawClient) -> None:
    telemetry_on(client, 100)
    upload(client, 0, p.ProfileKind.SPEED_ANGLE, [(0.0, 2.0), (math.pi, 4.0)], 0, 0.2)
    client.ack(p.ProfileStart(1))
    ev = client.event(p.EventCode.PROFILE_DONE, 2.0)
    assert ev is not None and ev.wheel == 0
    during = [
        f.msg
        for f in client.log
        if isinstance(f.msg, p.Telemetry) and f.msg.mode0 == p.WheelMode.PROFILE
    ]
    assert during and all(2.0 <= t.sp0_rad_s <= 4.0 for t in during)


# ---------------------------------------------------------------------------------- the line


def test_garbage_is_survived_and_counted(client: RawClient) -> None:
    telemetry_on(client, 100)
    before = client.telemetry().rx_errors
    rng = random.Random(5)
    bad_crc = bytearray(p.encode(p.Heartbeat(), 9))
    bad_crc[-2] ^= 0x40 if bad_crc[-2] != 0x40 else 0x01
    junk = [
        bytes(rng.randrange(1, 256) for _ in range(100)) + b"\0",  # too long: length
        bytes(bad_crc),  # crc
        p.encode_raw(0x3F, 9, 0, b""),  # unknown type
        p.encode_raw(p.MsgType.SET_DUTY, 9, 0, b"\x01"),  # payload length
        b"\x02\x01\0",  # decoded length below 6
    ]
    client.write(b"\0\0" + b"".join(junk) + b"\0")
    client.hello()
    tel = client.messages(p.Telemetry, 1.0, 2)[-1]
    assert (tel.rx_errors - before) & 0xFFFF == len(junk)
    flagged = [
        f.msg.flags & p.TelemetryFlag.RX_ERROR
        for f in client.log
        if isinstance(f.msg, p.Telemetry) and f.msg.rx_errors != before
    ]
    assert flagged and flagged[0]


def test_valid_frame_of_a_device_type_is_refused(client: RawClient) -> None:
    seq = client.next_seq()
    client.write(p.encode(p.Ack(1, 2, 0, 3), seq))
    ans = client.answer(seq, p.MsgType.ACK).msg
    assert isinstance(ans, p.Nack) and ans.error == E.E_UNKNOWN_TYPE


def test_frames_split_byte_by_byte(client: RawClient) -> None:
    seq = client.next_seq()
    for byte in p.encode(p.SetDuty(1, 0.0, 0.0), seq):
        client.write(bytes([byte]))
        client.pump(0.002)
    assert isinstance(client.answer(seq, p.MsgType.SET_DUTY).msg, p.Ack)


def test_back_to_back_frames_in_one_write(client: RawClient) -> None:
    client.keepalive_s = None
    s1, s2 = client.next_seq(), client.next_seq()
    client.write(p.encode(p.Heartbeat(), s1) + p.encode(p.SetWatchdog(500), s2))
    assert isinstance(client.answer(s1, p.MsgType.HEARTBEAT).msg, p.Ack)
    assert isinstance(client.answer(s2, p.MsgType.SET_WATCHDOG).msg, p.Ack)
