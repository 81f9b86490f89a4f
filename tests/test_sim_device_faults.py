"""Faults on demand: a host comes through all of them and never accepts a corrupt frame.

Everything here runs the ``sim://`` URL in lockstep, so a fault pattern (seeded) replays exactly
and the tests take no wall-clock time to speak of. "Never accepts a corrupt frame" is checked
against what was really sent: the bytes before the fault injector, recorded on the way.
"""

from __future__ import annotations

import time
from typing import Any

import pytest
import serial

import sim_backend.transports  # noqa: F401  (registers sim://)
from eccbridge import protocol as p
from sim_backend.device.core import VirtualDevice
from sim_backend.faults import Direction, FaultConfig, FaultInjector, FaultyPort
from sim_backend.transports.link import SimLink, Wire


class Host:
    """A stop-and-wait host with retries (RETRANSMIT, same seq), as the protocol asks."""

    def __init__(self, port: Any) -> None:
        self.port = port
        self.decoder = p.StreamDecoder()
        self.frames: list[p.Frame] = []
        self.sent: set[bytes] = set()
        self.seq = 0

    @property
    def link(self) -> SimLink:
        link: SimLink = self.port.link
        return link

    def read(self, timeout_s: float) -> list[p.Frame]:
        """The frames completed within ``timeout_s`` of device time (returns at the first)."""
        deadline = self.link.now_s + timeout_s
        new: list[p.Frame] = []
        while not new and self.link.now_s < deadline:
            self.port.timeout = deadline - self.link.now_s
            new = self.decoder.feed(self.port.read(max(1, self.port.in_waiting)))
        self.frames += new
        return new

    def wait(self, seconds: float) -> None:
        """Read everything for ``seconds`` of device time."""
        end = self.link.now_s + seconds
        while self.link.now_s < end:
            self.read(end - self.link.now_s)

    def command(self, msg: Any, tries: int = 12, timeout_s: float = 0.05) -> p.Ack | p.Nack:
        self.seq = (self.seq + 1) & 0xFFFF
        mtype = p.message_type(msg)
        for attempt in range(tries):
            data = p.encode(msg, self.seq, p.HeaderFlag.RETRANSMIT if attempt else 0)
            self.sent.add(data)
            self.port.write(data)
            deadline = self.link.now_s + timeout_s
            while self.link.now_s < deadline:
                for f in self.read(deadline - self.link.now_s):
                    if isinstance(f.msg, p.Ack | p.Nack) and (f.msg.cmd_seq, f.msg.cmd_type) == (
                        self.seq,
                        mtype,
                    ):
                        return f.msg
        raise AssertionError(f"{type(msg).__name__} never answered in {tries} tries")

    def run(self, seconds: float, heartbeat_s: float = 0.2) -> None:
        end = self.link.now_s + seconds
        while self.link.now_s < end:
            self.command(p.Heartbeat())
            stop = min(end, self.link.now_s + heartbeat_s)
            while self.link.now_s < stop:
                self.read(stop - self.link.now_s)


def record_true_output(link: SimLink, monkeypatch: pytest.MonkeyPatch) -> bytearray:
    """The device's bytes as sent, before the injector damages them."""
    true = bytearray()
    mangle = link.injector.mangle

    def spy(data: bytes, direction: Direction) -> bytes:
        if direction is Direction.TO_HOST:
            true.extend(data)
        return mangle(data, direction)

    monkeypatch.setattr(link.injector, "mangle", spy)
    return true


def record_device_frames(link: SimLink, monkeypatch: pytest.MonkeyPatch) -> list[p.Frame]:
    """Every frame the device's firmware logic accepted (the Python port's: see
    :func:`python_port`)."""
    accepted: list[p.Frame] = []
    dev = link.device
    assert isinstance(dev, VirtualDevice)
    handle = dev.fw.handle

    def spy(frame: p.Frame, now_us: int, raw: tuple[int, int]) -> None:
        accepted.append(frame)
        handle(frame, now_us, raw)

    monkeypatch.setattr(dev.fw, "handle", spy)
    return accepted


def python_port(monkeypatch: pytest.MonkeyPatch) -> None:
    """Devices opened from now on run the Python port, whose calls a test can spy on (the
    native device gives the same bytes: tests/test_sim_device_native.py)."""
    monkeypatch.setenv("ECCBRIDGE_DEVICE_NATIVE", "0")


def frames_as_sent(stream: bytes | bytearray) -> set[bytes]:
    return {seg + b"\0" for seg in bytes(stream).split(b"\0") if seg}


def reencode(frame: p.Frame) -> bytes:
    return p.encode(frame.msg, frame.seq, frame.flags)


def test_corruption_both_ways_never_yields_a_corrupt_frame(monkeypatch: pytest.MonkeyPatch) -> None:
    python_port(monkeypatch)
    port = serial.serial_for_url("sim://?lockstep=1&baud=1000000&corrupt_rate=0.002&seed=7")
    try:
        host = Host(port)
        true = record_true_output(host.link, monkeypatch)
        at_device = record_device_frames(host.link, monkeypatch)
        host.command(p.SetWatchdog(10000))
        assert host.command(p.SetTelemetry(500, 1)) == p.Ack(
            host.seq, p.MsgType.SET_TELEMETRY, 0, 500
        )
        host.command(p.SetDuty(3, 1.0, 0.6))
        host.run(6.0)
        sent = frames_as_sent(true)
        # The host: every frame it accepted is one the device sent, unaltered.
        assert host.frames and all(reencode(f) in sent for f in host.frames)
        assert host.decoder.stats.dropped > 20  # damaged frames were seen and counted
        # Lost telemetry is counted exactly by the tel_seq gaps.
        tel = [f.msg.tel_seq for f in host.frames if isinstance(f.msg, p.Telemetry)]
        true_tel = {
            f.msg.tel_seq
            for f in p.StreamDecoder().feed(bytes(true))
            if isinstance(f.msg, p.Telemetry)
        }
        gaps = (tel[-1] - tel[0] + 1) - len(tel)
        assert gaps > 0 and gaps == len({s for s in true_tel if tel[0] <= s <= tel[-1]}) - len(tel)
        # The device: every command it accepted is one the host sent, unaltered.
        assert at_device and all(reencode(f) in host.sent for f in at_device)
        dev = host.link.device
        assert isinstance(dev, VirtualDevice) and dev.fw.out.tel_dropped == 0
        last = [f.msg for f in host.frames if isinstance(f.msg, p.Telemetry)][-1]
        assert last.rx_errors > 0  # it counted the corrupted commands it dropped
    finally:
        port.close()


def test_commands_get_through_a_lossy_line_exactly_once(monkeypatch: pytest.MonkeyPatch) -> None:
    python_port(monkeypatch)
    url = "sim://?lockstep=1&baud=115200&drop_rate=0.01&corrupt_rate=0.005&seed=11"
    port = serial.serial_for_url(url)
    try:
        host = Host(port)
        at_device = record_device_frames(host.link, monkeypatch)
        host.command(p.SetWatchdog(10000))
        for _round in range(3):
            n = 24
            ack = host.command(p.ProfileBegin(0, p.ProfileKind.DUTY_TIME, n, 0, 0.0))
            assert isinstance(ack, p.Ack)
            pts = [(i * 0.01, 0.2) for i in range(n)]
            for i in range(0, n, 6):
                ans = host.command(p.profile_data(0, i, pts[i : i + 6]))
                # A chunk applied twice would be refused as out of order: never happens.
                assert ans == p.Ack(host.seq, p.MsgType.PROFILE_DATA, 0, i + 6)
        assert isinstance(host.command(p.ProfileStart(1)), p.Ack)
        dev = host.link.device
        assert isinstance(dev, VirtualDevice)
        assert dev.fw.motion.w[0].table.received == 24
        retransmitted = [f for f in at_device if f.flags & p.HeaderFlag.RETRANSMIT]
        assert retransmitted  # the line did lose some, and the retries were needed
        assert host.link.injector.counters.dropped[Direction.TO_DEVICE] > 0
    finally:
        port.close()


def test_latency_delays_every_byte_each_way() -> None:
    port = serial.serial_for_url("sim://?lockstep=1&baud=1000000&latency_s=0.05")
    try:
        host = Host(port)
        host.read(0.2)  # the boot event
        t0 = host.link.now_s
        host.command(p.Heartbeat(), tries=1, timeout_s=1.0)
        rtt = host.link.now_s - t0
        wire = (8 + 16) * 10 / 1_000_000
        assert 0.1 + wire <= rtt <= 0.1 + wire + 0.002
    finally:
        port.close()


def test_bytes_never_arrive_faster_than_the_baud_rate() -> None:
    port = serial.serial_for_url("sim://?lockstep=1")  # 115200 baud: 86.8 us per byte
    try:
        host = Host(port)
        host.read(0.05)
        t0 = host.link.now_s
        port.write(p.encode(p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH), 5))
        got: list[p.Frame] = []
        while not any(isinstance(f.msg, p.HelloReply) for f in got):
            got += host.read(0.001)
        wire_s = (14 + 38) * 10 / 115200  # HELLO in, HELLO_REPLY out
        assert wire_s <= host.link.now_s - t0 <= wire_s + 0.002
        host.command(p.SetWatchdog(10000))
        host.command(p.SetTelemetry(1000, 1))
        t1 = host.link.now_s
        total = 0
        while host.link.now_s < t1 + 1.0:
            port.timeout = 0.01
            total += len(port.read(4096))
        assert 0.6 * 11520 < total <= 11520  # close to, never above, the line's 11520 bytes/s
    finally:
        port.close()


def test_wire_paces_bytes_exactly() -> None:
    w = Wire(10_000)  # 1 ms per byte
    w.send(b"abcde", 0.0)
    w.send(b"fg", 0.002)  # queues behind the first five
    assert [w.ready(t / 1000) for t in (0, 1, 3, 5, 6, 7)] == [0, 1, 3, 5, 6, 7]
    assert w.take(0.0045) == b"abcd"
    assert w.backlog(0.0045) == 3
    w.send(b"h", 0.1)  # after a gap
    assert w.next_arrival_s() == pytest.approx(0.005)
    assert w.take(1.0) == b"efgh"


def test_receive_ring_overflows_as_on_the_avr(monkeypatch: pytest.MonkeyPatch) -> None:
    python_port(monkeypatch)
    port = serial.serial_for_url("sim://?lockstep=1&baud=1000000&rx_drain_ms=20")
    try:
        host = Host(port)
        at_device = record_device_frames(host.link, monkeypatch)
        host.command(p.SetWatchdog(10000), timeout_s=0.1)
        host.command(p.SetTelemetry(100, 0), timeout_s=0.1)
        host.command(p.ProfileBegin(0, p.ProfileKind.DUTY_TIME, 24, 0, 0.0), timeout_s=0.1)
        burst = b"".join(
            p.encode(
                p.profile_data(0, 6 * i, [(0.01 * (6 * i + k), 0.1) for k in range(6)]), 200 + i
            )
            for i in range(4)
        )  # 240 bytes within 2.4 ms: the stalled loop's 64-byte ring cannot hold them
        host.sent |= frames_as_sent(burst)
        port.write(burst)
        host.wait(0.1)
        tel = [f.msg for f in host.frames if isinstance(f.msg, p.Telemetry)]
        assert tel[-1].rx_overflows > 100
        assert any(t.flags & p.TelemetryFlag.RX_ERROR for t in tel)  # once, after the loss
        data_acks = [
            f
            for f in host.frames
            if isinstance(f.msg, p.Ack) and f.msg.cmd_type == p.MsgType.PROFILE_DATA
        ]
        assert len(data_acks) < 4
        # The cut frame's head is still in the decoder: it spoils the next command (CRC), which
        # the host then retries. The host comes through; nothing cut was ever accepted.
        assert isinstance(host.command(p.Heartbeat(), timeout_s=0.1), p.Ack)
        host.wait(0.1)
        tel = [f.msg for f in host.frames if isinstance(f.msg, p.Telemetry)]
        assert tel[-1].rx_errors > 0
        assert all(reencode(f) in host.sent for f in at_device)
    finally:
        port.close()


def test_disconnect_raises_like_a_pulled_cable() -> None:
    port = serial.serial_for_url("sim://?lockstep=1&disconnect_after_s=0.3", timeout=0.1)
    try:
        host = Host(port)
        host.command(p.Heartbeat())
        with pytest.raises(serial.SerialException, match="disconnect"):
            for _ in range(10):
                port.read(1000)
        with pytest.raises(serial.SerialException):
            port.write(b"\0")
    finally:
        port.close()


def test_reset_delay_swallows_early_bytes_then_boots() -> None:
    port = serial.serial_for_url("sim://?lockstep=1&reset_delay_s=0.5", timeout=0.1)
    try:
        host = Host(port)
        port.write(p.encode(p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH), 1))  # during the reset
        first = host.read(2.0)
        assert first and isinstance(first[0].msg, p.Event)
        assert first[0].msg.event == p.EventCode.BOOT
        assert host.link.now_s >= 0.5
        assert not any(isinstance(f.msg, p.HelloReply) for f in host.frames)  # it was swallowed
        assert host.link.bytes_lost_in_bootloader > 0
        assert isinstance(host.command(p.Heartbeat()), p.Ack)
    finally:
        port.close()


def test_dtr_pulse_resets_the_board() -> None:
    port = serial.serial_for_url("sim://?lockstep=1", timeout=0.1)
    try:
        host = Host(port)
        host.read(0.05)
        host.command(p.SetWatchdog(2000))
        port.dtr = False
        port.dtr = True
        boot = host.read(0.05)
        assert boot and isinstance(boot[0].msg, p.Event) and boot[0].msg.event == p.EventCode.BOOT
        assert boot[0].seq == 0  # a fresh board: its transmit counter starts over
    finally:
        port.close()


def test_injector_is_reproducible_and_counts() -> None:
    cfg = FaultConfig(corrupt_rate=0.1, drop_rate=0.1, seed=3, fault_dir="to_host")
    data = bytes(range(1, 256)) * 20
    a, b = FaultInjector(cfg), FaultInjector(cfg)
    out = a.mangle(data, Direction.TO_HOST)
    assert out == b.mangle(data, Direction.TO_HOST)
    assert len(out) == len(data) - a.counters.dropped[Direction.TO_HOST]
    assert 0.07 * len(data) < a.counters.corrupted[Direction.TO_HOST] < 0.13 * len(data)
    assert a.mangle(data, Direction.TO_DEVICE) == data  # the other direction is clean


def test_faulty_port_wraps_any_port() -> None:
    inner = serial.serial_for_url("loop://", timeout=0.01)
    port = FaultyPort(
        inner, FaultConfig(drop_rate=0.5, latency_s=0.05, disconnect_after_s=0.5, seed=2)
    )
    try:
        port.write(bytes(range(1, 201)))
        assert port.read(200) == b""  # the latency holds everything back for 50 ms
        time.sleep(0.06)
        port.timeout = 0.05
        got = port.read(200)
        assert 20 < len(got) < 180  # the drops, both ways
        time.sleep(0.5)
        with pytest.raises(serial.SerialException):
            port.read(1)
    finally:
        port.close()
