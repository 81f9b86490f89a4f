"""The simulated line's timing: sub-tick delivery, lockstep repeatability, a device that falls
behind real time (it slips, says so and stays answerable), the host on a real-time device clock.

The real-time driver is tested on a fake clock, so that "the machine is slow" is something the
test makes happen rather than something it hopes for.
"""

from __future__ import annotations

import time
from typing import Any

import pytest
import serial

import sim_backend.transports  # noqa: F401  (registers sim://)
from eccbridge import protocol as p
from eccbridge.errors import UsageError
from eccbridge.rig import Rig
from sim_backend.device.body import LineModel
from sim_backend.device.core import VirtualDevice
from sim_backend.device.native_device import NativeDevice
from sim_backend.transports.link import (
    MAX_BEHIND_S,
    MAX_SPEED,
    SLICE_WALL_S,
    RealTimeDriver,
    SimLink,
    check_speed,
)
from sim_backend.transports.options import SimOptions

HEARTBEAT_BYTES, ACK_BYTES = 8, 16


def _link(baud: int = 1_000_000) -> SimLink:
    return SimOptions(LineModel(), baud=baud).build_link()


def _frames(data: bytes) -> list[p.Frame]:
    return p.StreamDecoder().feed(data)


@pytest.mark.parametrize("baud", [1_000_000, 115200])
@pytest.mark.parametrize("offset_ticks", [0.0, 0.3, 0.77])
def test_an_answer_leaves_when_its_command_has_arrived_not_at_the_next_tick(
    baud: int, offset_ticks: float
) -> None:
    link = _link(baud)
    link.advance(50)
    link.host_read()
    byte_s = 10 / baud
    t_write = link.now_s - link.tick_s + offset_ticks * link.tick_s  # within the last tick run
    link.host_write(p.encode(p.Heartbeat(), 7), at_s=t_write)
    link.advance(10)  # the next ticks deliver it
    ack_end = t_write + (HEARTBEAT_BYTES + ACK_BYTES) * byte_s
    seg = link.to_host._segments
    starts = [s[0] for s in seg]
    # The ACK's first byte arrives one byte after the command's delimiter: no wait for a tick.
    assert any(abs(s - (t_write + (HEARTBEAT_BYTES + 1) * byte_s)) < 1e-12 for s in starts)
    got = link.to_host.take(ack_end)
    assert any(isinstance(f.msg, p.Ack) and f.msg.cmd_seq == 7 for f in _frames(got))


def test_lockstep_runs_are_bit_for_bit_repeatable() -> None:
    def session() -> bytes:
        port = serial.serial_for_url("sim://?lockstep=1&baud=1000000&model=line", timeout=0.01)
        try:
            out = bytearray()
            for seq, msg in enumerate(
                [
                    p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH),
                    p.SetWatchdog(2000),
                    p.SetTelemetry(500, 1),
                    p.SetSpeed(3, 12.0, -6.0),
                ],
                start=1,
            ):
                port.write(p.encode(msg, seq))
                out += port.read(200)
            for k in range(40):
                port.write(p.encode(p.Heartbeat(), 100 + k))
                out += port.read(333)
            return bytes(out)
        finally:
            port.close()

    first, second = session(), session()
    assert len(first) > 5000
    assert first == second


class FakeClock:
    """Wall time that passes only when the test (or a slow device) says so."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _slow_link(clock: FakeClock, cost_s: float) -> SimLink:
    """A link whose device needs ``cost_s`` of (fake) wall time per 1 ms tick."""
    link = _link()
    device = link.device
    if isinstance(device, NativeDevice):
        run_ticks = device.run_ticks

        def slow_run(n: int, *args: Any) -> tuple[int, list[tuple[int, bytes]]]:
            ran, pieces = run_ticks(n, *args)
            clock.t += cost_s * ran
            return ran, pieces

        device.run_ticks = slow_run  # type: ignore[method-assign]
        return link
    assert isinstance(device, VirtualDevice)
    step = device.step

    def slow_step() -> None:
        clock.t += cost_s
        step()

    device.step = slow_step  # type: ignore[method-assign]
    return link


def test_the_driver_answers_on_time_from_between_the_ticks() -> None:
    clock = FakeClock()
    link = _link()
    driver = RealTimeDriver(link, 1.0, clock)
    driver.start()
    clock.t += 0.0104  # mid-tick
    driver.run()
    link.host_take(driver.link_time(clock()))
    wrote = driver.link_time(clock())
    link.host_write(p.encode(p.Heartbeat(), 3), at_s=wrote)
    driver.run()  # runs ahead to where the command has arrived: its input is known
    assert link.answer_due_s == pytest.approx(wrote + (HEARTBEAT_BYTES + ACK_BYTES) * 1e-5)
    assert driver.next_wake(0.002) == pytest.approx(driver.wall_time(link.answer_due_s))
    clock.t = driver.wall_time(link.answer_due_s)
    got = _frames(link.host_take(driver.link_time(clock())))
    assert any(isinstance(f.msg, p.Ack) and f.msg.cmd_seq == 3 for f in got)


def test_a_device_that_falls_behind_slips_says_so_and_stays_answerable() -> None:
    clock = FakeClock()
    link = _slow_link(clock, cost_s=0.003)  # three times slower than real time
    told: list[float] = []
    driver = RealTimeDriver(link, 1.0, clock, on_behind=told.append)
    driver.start()
    link.host_write(p.encode(p.SetTelemetry(100, 0), 1), at_s=0.0)
    for _ in range(400):  # about 2 s of wall time: the device falls far behind
        driver.run()
    assert told and driver.slipped_s > 0.5
    behind_before = driver.link_time(clock()) - link.now_s
    assert behind_before / driver.speed <= MAX_BEHIND_S + SLICE_WALL_S + 0.007  # + 2 ticks
    # A command written now is answered within a few ticks of the device's work, not never.
    t_ask = clock()
    link.host_write(p.encode(p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH), 9), driver.input_s(t_ask))
    replies: list[p.Frame] = []
    while not replies and clock() - t_ask < 0.2:
        driver.run()
        clock.t = max(clock.t, driver.next_wake(0.002))
        got = _frames(link.host_take(driver.link_time(clock())))
        replies = [f for f in got if isinstance(f.msg, p.HelloReply)]
    assert replies, "no HELLO_REPLY within 0.2 s of wall time"
    assert clock() - t_ask < 0.1
    # And the device says so itself: its telemetry flags CONTROL_OVERRUN.
    for _ in range(50):
        driver.run()
    frames = _frames(link.host_take(driver.link_time(clock()) + 1.0))
    tel = [f.msg for f in frames if isinstance(f.msg, p.Telemetry)]
    assert tel and any(t.flags & p.TelemetryFlag.CONTROL_OVERRUN for t in tel)
    assert tel[-1].overruns > 0


def test_one_run_does_a_bounded_slice_however_far_behind() -> None:
    clock = FakeClock()
    link = _slow_link(clock, cost_s=0.0005)
    driver = RealTimeDriver(link, MAX_SPEED, clock)
    driver.start()
    clock.t += 10.0  # ten seconds late: 10^4 s of device time at x1000
    before = clock()
    driver.run()
    assert clock() - before <= 0.006  # one slice (5 ms) and one batch of ticks
    assert driver.slips == 1


@pytest.mark.parametrize("speed", [0.0, -1.0, float("nan"), float("inf"), 1e300, MAX_SPEED * 1.01])
def test_speed_is_bounded(speed: float) -> None:
    with pytest.raises(UsageError, match="speed must be a positive number up to 1000"):
        check_speed(speed)
    with pytest.raises(UsageError, match="speed must be a positive number up to 1000"):
        SimOptions(speed=speed)


def test_the_host_measures_time_on_a_real_time_device_clock() -> None:
    """On a sped-up ``sim://`` port a second of the rig's time is a twentieth of the wall's."""
    with Rig.open("sim://?speed=20&baud=1000000&model=line") as rig:
        t0, w0 = rig.clock(), time.monotonic()
        rig.sleep(1.0)
        wall = time.monotonic() - w0
        assert rig.clock() - t0 >= 1.0
        assert wall < 0.5
