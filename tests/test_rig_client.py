"""The rig client against the in-process simulated device (``sim://?lockstep=1``) and fakes."""

from __future__ import annotations

import threading
from typing import Any

import pytest
import serial

import sim_backend.transports  # noqa: F401  (registers sim://)
from eccbridge import protocol as p
from eccbridge.errors import UsageError
from eccbridge.rig import Rig, Sample, TimeUnwrapper, open_port
from eccbridge.rig.errors import (
    DeviceRefusedError,
    ProtocolMismatchError,
    RigConnectionError,
    RigTimeoutError,
)

LOCKSTEP = "sim://?lockstep=1"


class Recorder:
    """A pyserial-like proxy that keeps every frame the host wrote."""

    def __init__(self, port: Any) -> None:
        self.port = port
        self.decoder = p.StreamDecoder()
        self.sent: list[p.Frame] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.port, name)

    def __setattr__(self, name: str, value: Any) -> None:
        if name in ("port", "decoder", "sent"):
            object.__setattr__(self, name, value)
        else:
            setattr(self.port, name, value)

    def write(self, data: bytes) -> int:
        self.sent.extend(self.decoder.feed(data))
        n: int = self.port.write(data)
        return n


def sent_types(rec: Recorder) -> list[p.MsgType]:
    return [f.type for f in rec.sent if f.type != p.MsgType.HEARTBEAT]


def test_handshake_reports_the_device() -> None:
    with Rig.open(LOCKSTEP) as rig:
        assert rig.info is not None
        assert rig.info.reply.protocol_version == p.PROTOCOL_VERSION
        assert rig.info.board_name == "virtual"
        assert rig.info.has(p.Capability.GROUND_TRUTH)
        assert any(line.startswith("board: virtual") for line in rig.info.lines())
        assert rig.connected
    assert not rig.connected


def test_telemetry_reaches_queue_listener_and_latest() -> None:
    seen: list[Sample] = []
    with Rig.open(LOCKSTEP) as rig:
        granted = rig.set_telemetry(100, ground_truth=True)
        assert 0 < granted <= 100
        rig.add_listener(seen.append)
        with rig.subscribe() as queue:
            rig.set_duty(d0=0.6)
            rig.sleep(1.0)
        queued = list(queue)
        assert rig.latest is not None and rig.latest.duty0 == pytest.approx(0.6, abs=1e-3)
    assert len(queued) >= granted * 0.5
    assert seen[: len(queued)] == queued
    with_truth = [s for s in queued if s.truth is not None]
    assert len(with_truth) >= 0.9 * len(queued)  # the device skips one when its line is full
    assert all(s.truth is not None and s.truth.t_us == s.telemetry.t_us for s in with_truth)
    times = [s.t_s for s in seen]
    assert times == sorted(times)
    assert rig.stats.telemetry_lost == 0
    assert rig.stats.frames_ok > rig.stats.telemetry


def test_refused_command_raises_device_refused() -> None:
    with Rig.open(LOCKSTEP) as rig:
        with pytest.raises(DeviceRefusedError, match="SET_DUTY: E_OUT_OF_RANGE") as info:
            rig.set_duty(d0=2.0)
        assert info.value.code == p.ErrorCode.E_OUT_OF_RANGE
        with pytest.raises(UsageError):
            rig.set_duty()


def test_estop_latches_until_cleared() -> None:
    with Rig.open(LOCKSTEP) as rig:
        rig.estop()
        with pytest.raises(DeviceRefusedError, match="E_ESTOP_ACTIVE"):
            rig.set_duty(d0=0.5)
        rig.clear_estop()
        rig.set_duty(d0=0.5)


def test_motors_stopped_on_exit_even_after_an_exception() -> None:
    recorders: list[Recorder] = []

    def opener() -> Any:
        rec = Recorder(open_port(LOCKSTEP))
        recorders.append(rec)
        return rec

    with pytest.raises(RuntimeError), Rig.connect(opener, LOCKSTEP) as rig:
        rig.set_duty(d0=0.8, d1=-0.3)
        raise RuntimeError("boom")
    types = sent_types(recorders[0])
    assert types[-1] == p.MsgType.STOP
    assert types.index(p.MsgType.SET_DUTY) < len(types) - 1


def test_heartbeats_keep_the_device_watchdog_fed() -> None:
    events: list[p.Event] = []
    with Rig.open(LOCKSTEP) as rig:
        rig.add_event_listener(events.append)
        rig.set_telemetry(50)
        rig.set_duty(d0=0.5)
        rig.sleep(3.0)  # six watchdog periods with no command from the caller
        assert rig.stats.heartbeats >= 3 * 5
        assert rig.latest is not None
        assert not rig.latest.telemetry.flags & p.TelemetryFlag.HOST_TIMEOUT
        assert rig.latest.duty0 == pytest.approx(0.5, abs=1e-3)
    assert not [e for e in events if e.event == p.EventCode.HOST_TIMEOUT]


def test_corrupted_line_counts_losses_and_commands_still_complete() -> None:
    url = "sim://?lockstep=1&corrupt_rate=0.002&seed=3&fault_dir=to_host"
    with Rig.open(url, command_timeout_s=0.05, retries=5) as rig:
        rig.set_telemetry(150)
        for duty in (0.1, 0.2, 0.3, 0.4):
            rig.set_duty(d0=duty)
            rig.sleep(0.5)
    st = rig.stats
    assert st.dropped_total > 0
    assert st.telemetry_lost > 0
    assert st.frames_ok > 0


def test_unplugged_port_raises_connection_error() -> None:
    with Rig.open("sim://?lockstep=1&disconnect_after_s=0.5") as rig:
        rig.set_telemetry(50)
        with pytest.raises(RigConnectionError, match="lost sim://"):
            rig.sleep(5.0)
        with pytest.raises(RigConnectionError):
            rig.set_duty(d0=0.1)
    # leaving the block after the loss does not raise again and joins the threads
    assert not [t for t in threading.enumerate() if t.name.startswith("eccbridge-")]


def test_reconnect_restores_the_last_commanded_state() -> None:
    url = "sim://?lockstep=1&disconnect_after_s=0.6"
    with Rig.open(url, reconnect=True) as rig:
        rig.set_telemetry(50)
        rig.set_duty(d0=0.4, d1=-0.2)
        rig.sleep(0.3)
        first = rig.info
        deadline = 40
        while rig.stats.reconnects == 0 and deadline:
            rig.sleep(0.1)
            deadline -= 1
        assert rig.stats.reconnects >= 1
        assert rig.info is not first
        rig.sleep(0.2)
        assert rig.latest is not None
        assert rig.latest.duty0 == pytest.approx(0.4, abs=1e-3)
        assert rig.latest.duty1 == pytest.approx(-0.2, abs=1e-3)
    assert not [t for t in threading.enumerate() if t.name.startswith("eccbridge-")]


class FakeDevice:
    """A scripted device: answers HELLO with the given versions, or never."""

    def __init__(self, version: int, schema: int, answer: bool = True) -> None:
        self.version, self.schema, self.answer = version, schema, answer
        self.timeout: float | None = 0.02
        self._out = bytearray()
        self._cv = threading.Condition()
        self._decoder = p.StreamDecoder()

    @property
    def in_waiting(self) -> int:
        return len(self._out)

    def write(self, data: bytes) -> int:
        with self._cv:
            for frame in self._decoder.feed(data):
                if frame.type == p.MsgType.HELLO and self.answer:
                    reply = p.HelloReply(
                        frame.seq, self.version, self.schema, 9, 9, 9, 3, 2, 24, 1920,
                        1000, 100, 500, 115200, 0, 0,
                    )  # fmt: skip
                    self._out += p.encode(reply, 1)
                elif frame.type != p.MsgType.HELLO:
                    self._out += p.encode(p.Ack(frame.seq, frame.type, 0, 0), 2)
            self._cv.notify_all()
        return len(data)

    def read(self, size: int = 1) -> bytes:
        with self._cv:
            self._cv.wait_for(lambda: self._out, self.timeout)
            out = bytes(self._out[:size])
            del self._out[:size]
            return out

    def close(self) -> None:
        pass


def test_protocol_mismatch_names_both_versions() -> None:
    with pytest.raises(ProtocolMismatchError) as info:
        Rig.connect(lambda: FakeDevice(7, 0x12345678), "fake")
    text = str(info.value)
    assert f"version {p.PROTOCOL_VERSION}" in text and "version 7" in text
    assert f"0x{p.SCHEMA_HASH:08X}" in text and "0x12345678" in text


def test_silent_device_times_out_clearly() -> None:
    with pytest.raises(RigTimeoutError, match="no answer to HELLO from mute"):
        Rig.connect(
            lambda: FakeDevice(1, p.SCHEMA_HASH, answer=False), "mute", connect_timeout_s=0.3
        )


def test_failing_listener_is_reported_by_check() -> None:
    def bad(_sample: Sample) -> None:
        raise ValueError("disk full")

    with Rig.open(LOCKSTEP) as rig:
        rig.add_listener(bad)
        rig.set_telemetry(50)
        with pytest.raises(Exception, match="disk full"):
            rig.sleep(0.5)
        assert rig.stats.listener_errors == 1


def test_bad_ports_are_clear() -> None:
    with pytest.raises(RigConnectionError, match="cannot open /dev/nonexistent-eccbridge"):
        open_port("/dev/nonexistent-eccbridge")
    with pytest.raises(UsageError):
        open_port("nosuch://x")
    with pytest.raises(UsageError):
        open_port("sim://?no_such_option=1")
    assert isinstance(open_port("loop://"), serial.SerialBase)


def test_time_unwrapper_crosses_the_32_bit_wrap_and_resets() -> None:
    u = TimeUnwrapper()
    assert u(0xFFFF_FF00) == 0.0
    assert u(0x0000_0100) == pytest.approx(0x200 / 1e6)
    u.reset()
    assert u(5_000_000) == pytest.approx(0x200 / 1e6)
    assert u(6_000_000) == pytest.approx(1.0 + 0x200 / 1e6)
