"""The rig client under faults (issue 14): lost heartbeats, a device that stops, slow lines,
lost events, a device replaced under a profile, signals; and its API fixes (issue 15)."""

from __future__ import annotations

import logging
import os
import signal
import time
from typing import Any

import pytest
import serial

import sim_backend.transports  # noqa: F401  (registers sim://)
from eccbridge import profiles
from eccbridge import protocol as p
from eccbridge.rig import (
    DeviceRefusedError,
    HostTimeoutError,
    ModelStoppedError,
    Rig,
    RigTimeoutError,
    interrupt,
    open_port,
)
from eccbridge.rig.timing import MIN_TIMEOUT_S, RoundTrip

LOCKSTEP = "sim://?lockstep=1"


class Filter:
    """A pyserial-like proxy that can drop chosen frames on their way to or from the device."""

    def __init__(self, port: Any, drop_out: Any = None, drop_in: Any = None) -> None:
        object.__setattr__(self, "port", port)
        object.__setattr__(self, "drop_out", drop_out)  # frame -> bool, host to device
        object.__setattr__(self, "drop_in", drop_in)  # frame -> bool, device to host
        object.__setattr__(self, "out_decoder", p.StreamDecoder())
        object.__setattr__(self, "in_decoder", p.StreamDecoder())
        object.__setattr__(self, "dropped", [])
        object.__setattr__(self, "fail_reads_after", None)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.port, name)

    def __setattr__(self, name: str, value: Any) -> None:
        setattr(self.port, name, value)

    def write(self, data: bytes) -> int:
        if self.drop_out is not None:
            frames = self.out_decoder.feed(data)
            if frames and all(self.drop_out(f) for f in frames):
                self.dropped.extend(frames)
                return len(data)
        n: int = self.port.write(data)
        return n

    def read(self, size: int = 1) -> bytes:
        limit = self.fail_reads_after
        if limit is not None and self.port.device_clock.now_s() >= limit:
            raise serial.SerialException("cable pulled (test)")
        data: bytes = self.port.read(size)
        if self.drop_in is None or not data:
            return data
        kept = bytearray()
        for frame in self.in_decoder.feed(data):
            if self.drop_in(frame):
                self.dropped.append(frame)
            else:
                kept += p.encode(frame.msg, frame.seq, frame.flags)
        return bytes(kept)


def test_two_lost_heartbeats_do_not_trip_the_device_watchdog() -> None:
    # On main a lost heartbeat kept the channel for all four tries (0.4 s) and the next one
    # came 0.1 s later: two lost in a row left the device 1 s without a frame (watchdog 0.5 s).
    lost = [0]

    def drop(frame: p.Frame) -> bool:
        if frame.type == p.MsgType.HEARTBEAT and lost[0] < 2:
            lost[0] += 1
            return True
        return False

    with Rig.connect(lambda: Filter(open_port(LOCKSTEP), drop_out=drop), LOCKSTEP) as rig:
        rig.set_telemetry(50)
        rig.set_duty(d0=0.5)
        rig.sleep(2.0)  # raises HostTimeoutError if the device stopped listening
        assert lost[0] == 2 and rig.stats.heartbeats_unanswered >= 2
        assert rig.stats.host_timeouts == 0
        assert rig.latest is not None and rig.latest.duty0 == pytest.approx(0.5, abs=1e-3)


def test_a_device_that_stopped_listening_ends_the_work() -> None:
    muted = [False]
    with Rig.connect(
        lambda: Filter(open_port(LOCKSTEP), drop_out=lambda f: muted[0]), LOCKSTEP
    ) as rig:
        rig.set_telemetry(50)
        rig.set_duty(d0=0.5)
        muted[0] = True  # nothing reaches the device any more: its watchdog trips
        t0 = rig.clock()
        with pytest.raises(HostTimeoutError, match="stopped listening"):
            rig.sleep(30.0)
        assert rig.clock() - t0 < 1.0  # the wait ended at the device's report, not at 30 s
        assert rig.device_stopped is not None
        with pytest.raises(HostTimeoutError):
            rig.set_duty(d0=0.5)
        muted[0] = False
        rig.stop()  # still possible, and the way out stops the wheels too
    assert HostTimeoutError.exit_code == 3


def test_a_stopped_model_ends_the_work_with_exit_code_6() -> None:
    with Rig.open(LOCKSTEP) as rig:
        rig.set_telemetry(100, ground_truth=True)
        with pytest.raises(ModelStoppedError, match="simulated model stopped"):
            rig.set_speed(s0=13.0, s1=-13.0)  # lifts a foot after about 2.2 s
            rig.sleep(10.0)
        assert 1.0 < rig.clock() < 4.0
    assert ModelStoppedError.exit_code == 6


def test_50_ms_of_latency_each_way_works_and_sets_the_timeout() -> None:
    # On main every command failed ("command channel busy for 2 s"): the timeout was 100 ms.
    with Rig.open(LOCKSTEP + "&latency_s=0.05") as rig:
        rig.set_telemetry(50)
        for duty in (0.2, 0.4, 0.6):
            rig.set_duty(d0=duty)
            rig.sleep(0.3)
        srtt = rig.round_trip.srtt_s
        assert srtt is not None and 0.09 < srtt < 0.2
        assert rig.command_timeout_s > srtt
        assert rig.latest is not None and rig.latest.duty0 == pytest.approx(0.6, abs=1e-3)


def test_a_fixed_command_timeout_is_kept() -> None:
    url = LOCKSTEP + "&latency_s=0.05"
    with Rig.open(url, command_timeout_s=0.03, retries=1, stop_on_open=False) as rig:
        assert rig.command_timeout_s == 0.03  # 2 tries of 30 ms: less than the 100 ms round trip
        with pytest.raises(RigTimeoutError, match="after 2 tries of 30 ms"):
            rig.set_duty(d0=0.2)


def test_round_trip_estimator() -> None:
    rt = RoundTrip()
    assert rt.timeout_s >= 0.5  # before any measurement: room for a slow line's handshake
    for _ in range(20):
        rt.add(0.002)
    assert rt.timeout_s == MIN_TIMEOUT_S  # a cable: never below the old fixed timeout
    for _ in range(50):
        rt.add(0.12)
    assert 0.12 < rt.timeout_s < 0.5
    rt.add(float("nan"))
    assert rt.samples == 70


def test_a_lost_profile_done_event_does_not_hang_the_profile() -> None:
    def drop(frame: p.Frame) -> bool:
        return isinstance(frame.msg, p.Event) and frame.msg.event == p.EventCode.PROFILE_DONE

    prof = profiles.parse_inline("w0=speed:10@0.5s+duty:0.5@0.5s")
    with Rig.connect(lambda: Filter(open_port(LOCKSTEP), drop_in=drop), LOCKSTEP) as rig:
        rig.set_telemetry(100)
        final = profiles.run_profile(rig, prof, duration_s=20.0)  # a guard, not the end
        assert final.elapsed_s < 2.0  # on main: the guard's 20 s, the events never came
        port = rig._port
        assert isinstance(port, Filter) and len(port.dropped) >= 2


def test_a_profile_the_device_aborts_ends_the_run() -> None:
    prof = profiles.parse_inline("w0=duty:0.5@5s")
    with Rig.open(LOCKSTEP) as rig:
        rig.set_telemetry(100)

        def estop(pr: profiles.ProfileProgress) -> None:
            if pr.elapsed_s > 0.3:
                rig.estop()  # what another client, or the device itself, could do

        with pytest.raises(profiles.ProfileAbortedError, match="aborted the profile of wheel 0"):
            profiles.run_profile(rig, prof, on_progress=estop, duration_s=20.0)
        assert rig.clock() < 2.0


def test_a_reconnection_during_a_profile_ends_the_run_clearly() -> None:
    # On main the run waited for the reopened device's PROFILE_DONE forever.
    ports: list[Filter] = []

    def opener() -> Filter:
        port = Filter(open_port(LOCKSTEP))
        if not ports:
            object.__setattr__(port, "fail_reads_after", 0.8)
        ports.append(port)
        return port

    prof = profiles.parse_inline("w0=duty:0.5@3s")
    with Rig.connect(opener, LOCKSTEP, reconnect=True) as rig:
        rig.set_telemetry(100)
        with pytest.raises(profiles.ProfileAbortedError, match="lost and reopened"):
            profiles.run_profile(rig, prof, duration_s=30.0)
        assert rig.stats.reconnects == 1 and len(ports) == 2
        assert rig.clock() < 3.0


def test_run_profile_removes_its_event_listener() -> None:
    with Rig.open(LOCKSTEP) as rig:
        rig.set_telemetry(100)
        before = len(rig._event_listeners)
        profiles.run_profile(rig, profiles.parse_inline("w0=duty:0.5@0.2s"))
        assert len(rig._event_listeners) == before
        seen: list[p.Event] = []
        rig.add_event_listener(seen.append)
        rig.remove_event_listener(seen.append)
        assert len(rig._event_listeners) == before


def test_a_nack_names_the_field_its_value_and_the_range() -> None:
    with Rig.open(LOCKSTEP) as rig:
        with pytest.raises(DeviceRefusedError) as info:
            rig.set_speed(s0=99.0)
        assert "E_OUT_OF_RANGE" in str(info.value)
        assert "speed0_rad_s = 99 rad/s is outside the allowed [-40, 40] rad/s" in str(info.value)
        with pytest.raises(
            DeviceRefusedError, match=r"duty1 = -3 is outside the allowed \[-1, 1\]"
        ):
            rig.set_duty(d1=-3.0)
        with pytest.raises(
            DeviceRefusedError, match=r"timeout_ms = 20 ms is outside .*50\.\.10000"
        ):
            rig.set_watchdog(20)


def test_subscribe_without_telemetry_starts_the_default_rate(
    caplog: pytest.LogCaptureFixture,
) -> None:
    with Rig.open(LOCKSTEP) as rig:
        with caplog.at_level(logging.WARNING, logger="eccbridge.rig.client"):
            queue = rig.subscribe()
        assert any("telemetry was off" in r.getMessage() for r in caplog.records)
        with queue:
            first = queue.get(timeout_s=1.0)
        assert first is not None  # on main: nothing, ever
        caplog.clear()
        rig.set_telemetry(20)
        with caplog.at_level(logging.WARNING, logger="eccbridge.rig.client"), rig.subscribe():
            pass
        assert not caplog.records  # telemetry on: no warning, the rate is left alone


class _SignalInAFinaliser:
    """Delivers SIGINT while CPython runs a finaliser, where its exception is swallowed."""

    def __del__(self) -> None:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)  # the handler runs here; its KeyboardInterrupt is "ignored"


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_signal_swallowed_by_a_finaliser_still_ends_the_wait() -> None:
    # The race behind a Ctrl-C test that once exited 0: the exception raised by the signal
    # handler was lost in a __del__, and the run went on to its end.
    with interrupt.handled(), Rig.open(LOCKSTEP) as rig:
        obj = _SignalInAFinaliser()
        del obj  # the signal arrives and its exception is lost here
        assert interrupt.pending() is not None
        with pytest.raises(interrupt.Interrupted) as info:
            rig.sleep(30.0)
        assert info.value.exit_code == 130
        assert rig.clock() < 2.0


def test_a_watchdog_trip_while_idle_is_only_logged(caplog: pytest.LogCaptureFixture) -> None:
    # A host busy importing Rerun between the handshake and its first command may leave the
    # device silent for 500 ms: nothing moves, so the session goes on (and says so).
    muted = [False]
    with Rig.connect(
        lambda: Filter(open_port(LOCKSTEP), drop_out=lambda f: muted[0]), LOCKSTEP
    ) as rig:
        rig.set_telemetry(50)
        muted[0] = True
        with caplog.at_level(logging.INFO, logger="eccbridge.rig.client"):
            rig.sleep(1.0)
        muted[0] = False
        assert rig.device_stopped is None
        assert any("while its wheels were idle" in r.getMessage() for r in caplog.records)
        rig.set_duty(d0=0.3)
        rig.sleep(0.3)
