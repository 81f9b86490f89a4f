"""The native virtual device against the Python port of the firmware: the same bytes and duties.

The native device (:mod:`sim_backend.device.native_device`) runs the sketch's own C++ for the
firmware's logic and ``native_board.cpp`` for the board around it; the Python-backed one
(:class:`~sim_backend.device.core.VirtualDevice`) is the reference, itself checked bit for bit
against the C++ by ``tests/test_sim_device_firmware.py``. Here both run the same recorded
sessions on the same line, in lockstep: the firmware replay test's whole session (closed loop on
the physics, every profile kind, the emergency stop, the watchdog, retransmissions, bad frames;
the planar model stops on the way, which the board must report too), a stalled receive ring with
the ESTOP taken in the receive interrupt, a noisy and lossy line, a saturated 115200-baud line on
which the firmware drops telemetry for want of ring space, ground truth, the 1-D body (physics in
Python between native ticks) and a device falling behind real time. Everything the host receives
must be identical, and so must the duties the motors get at every tick (run tick by tick) and the
body's final state (run in batches, the native device's own way).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import pytest
from test_sim_device_firmware import RIG, Session, script, settings_script
from toolcheck import require_tool

from eccbridge import protocol as p
from sim_backend.device import firmware as fw
from sim_backend.device.body import BodyModel, LineModel
from sim_backend.device.core import DeviceConfig, VirtualDevice
from sim_backend.device.eeprom import Eeprom
from sim_backend.device.native_device import NativeDevice, library, virtual_device
from sim_backend.faults import FaultConfig
from sim_backend.transports.link import SimLink


@pytest.fixture(scope="module")
def native() -> None:
    require_tool("g++")
    assert library() is not None, "the native device did not build (see the log)"


class Twin(Session):
    """A lockstep session on one backend; ``per_tick`` runs the link one tick at a time and
    records the duties the motors get after each."""

    def __init__(
        self,
        native: bool,
        *,
        faults: FaultConfig | None = None,
        model: BodyModel | None = None,
        baud: int = fw.BAUD,
        per_tick: bool = False,
        eeprom: Eeprom | None = None,
    ) -> None:
        config = DeviceConfig(baud=baud, rx_drain_ms=faults.rx_drain_ms if faults else 0.0)
        self.eeprom = eeprom or Eeprom()

        def factory() -> VirtualDevice | NativeDevice:
            dev = virtual_device(model, config, native, self.eeprom)
            assert isinstance(dev, NativeDevice) == native
            return dev

        self.link = SimLink(factory, baud=baud, faults=faults)
        self.decoder = p.StreamDecoder()
        self.frames: list[p.Frame] = []
        self.seq = 0
        self.received = bytearray()
        self.duties: list[tuple[float, float]] = []
        self.per_tick = per_tick

    def run(self, ms: int, heartbeat_ms: int | None = 100) -> None:
        """As the replay test's session: a heartbeat before every heartbeat_ms-th tick."""
        i = 0
        while i < ms:
            if heartbeat_ms and i % heartbeat_ms == heartbeat_ms - 1:
                self.send(p.Heartbeat())
            step = heartbeat_ms - i % heartbeat_ms if heartbeat_ms else ms
            if heartbeat_ms and i % heartbeat_ms != heartbeat_ms - 1:
                step -= 1  # up to the next heartbeat
            step = min(step, ms - i)
            self._advance(step)
            i += step
        data = self.link.host_read()
        self.received += data
        self.frames += self.decoder.feed(data)

    def _advance(self, ticks: int) -> None:
        if not self.per_tick:
            self.link.advance(ticks)
            return
        for _ in range(ticks):
            self.link.advance(1)
            self.duties.append(self.link.device.motor_duty)  # type: ignore[attr-defined]

    def state(self) -> tuple[Any, ...]:
        dev = self.link.device
        assert isinstance(dev, VirtualDevice | NativeDevice)
        body = dev.body
        extra = getattr(body, "axle", None)
        return (
            body.rig.state,
            None if extra is None else extra.phi_rad,
            dev.model_error,
            dev.ticks,
            dev.rx_overflows,
            dev.frames_received,
            dev.estop_latched,
            self.link.now_s,
            bytes(self.eeprom.data),
            self.eeprom.writes,
            dev.sync_led,
            list(dev.sync_edges),
        )


def twins(
    play: Callable[[Twin], None], eeproms: tuple[Eeprom, Eeprom] | None = None, **kwargs: Any
) -> tuple[Twin, Twin]:
    """The session on the Python port and on the native device (each on its own EEPROM, given
    or blank); asserts they agree."""
    python = Twin(False, eeprom=eeproms[0] if eeproms else None, **kwargs)
    native = Twin(True, eeprom=eeproms[1] if eeproms else None, **kwargs)
    play(python)
    play(native)
    assert python.received, "the session made no output"
    if python.received != native.received:
        a, b = bytes(python.received), bytes(native.received)
        diff = (i for i, (x, y) in enumerate(zip(a, b, strict=False)) if x != y)
        i = next(diff, min(len(a), len(b)))
        around = slice(max(0, i - 32), i + 32)
        pytest.fail(
            f"the host's bytes part at byte {i} of {len(a)} (native {len(b)}):\n"
            f" python {a[around].hex()}\n native {b[around].hex()}"
        )
    assert python.duties == native.duties
    assert python.state() == native.state()
    return python, native


def count(s: Twin, pred: Callable[[p.Frame], bool]) -> int:
    return sum(1 for f in s.frames if pred(f))


def is_event(code: int) -> Callable[[p.Frame], bool]:
    return lambda f: isinstance(f.msg, p.Event) and f.msg.event == code


@pytest.mark.parametrize("per_tick", [False, True], ids=["batches", "tick-by-tick"])
@pytest.mark.usefixtures("native")
def test_the_replay_session_gives_the_same_bytes_and_duties(per_tick: bool) -> None:
    python, _native = twins(script, per_tick=per_tick)
    assert count(python, is_event(p.EventCode.PROFILE_DONE)) >= 3
    assert count(python, is_event(p.EventCode.ESTOP)) == 1
    assert count(python, is_event(p.EventCode.HOST_TIMEOUT)) == 1
    assert python.state()[2] is not None  # the planar model stopped (lift-off), on both
    if per_tick:
        assert len(set(python.duties)) > 100


def stalled_ring(s: Twin) -> None:
    s.raw(b"\0")
    s.send(p.SetTelemetry(100, 0))
    s.send(p.SetDuty(3, 0.6, -0.4))
    s.run(200)
    for i in range(4):  # a burst the stalled loop cannot take: the ring overflows
        s.send(p.profile_data(0, 0, [(0.1 * i, 0.0)] * 6))
    s.send(p.Estop())  # its bytes are lost to the parser; the interrupt still sees them
    s.run(100)
    s.send(p.ClearEstop())
    s.run(100)


@pytest.mark.usefixtures("native")
def test_a_stalled_ring_and_the_interrupts_estop_agree() -> None:
    python, _native = twins(stalled_ring, faults=FaultConfig(rx_drain_ms=15.0), per_tick=True)
    rx_overflows, estop = python.state()[4], python.state()[6]
    assert rx_overflows > 0 and not estop
    assert count(python, is_event(p.EventCode.ESTOP)) == 1
    cut = python.duties.index((0.0, 0.0), 200)
    assert 200 < cut < 230 and python.duties[cut - 1] != (0.0, 0.0)  # when the ESTOP arrived


def drive(s: Twin, rate_hz: int = 500, ground_truth: int = 0, ms: int = 1500) -> None:
    s.send(p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH))
    s.send(p.SetWatchdog(2000))
    s.send(p.SetTelemetry(rate_hz, ground_truth))
    s.send(p.SetSpeed(3, 9.0, -5.0))
    s.run(ms, heartbeat_ms=50)


@pytest.mark.usefixtures("native")
def test_a_noisy_lossy_line_gives_the_same_bytes() -> None:
    faults = FaultConfig(corrupt_rate=0.003, drop_rate=0.003, seed=5)
    python, _native = twins(drive, faults=faults, baud=1_000_000)
    tel = [f.msg for f in python.frames if isinstance(f.msg, p.Telemetry)]
    assert tel and tel[-1].rx_errors > 0  # the device counted damaged commands


def saturate(s: Twin) -> None:
    s.send(p.SetTelemetry(200, 0))  # capped at 142 Hz: 80 % of the line
    s.send(p.SetDuty(1, 0.5, 0.0))
    s.run(20)
    for i in range(40):  # answers crowd the ring: telemetry finds no room
        s.send(p.profile_data(0, 0, [(0.0, 0.0)] * 6))
        s.send(p.Heartbeat())
        if i % 4 == 3:
            s.run(3)
    s.run(300)


@pytest.mark.usefixtures("native")
def test_telemetry_dropped_for_want_of_ring_space_agrees() -> None:
    python, _native = twins(saturate, baud=115200, per_tick=True)
    seqs = [f.msg.tel_seq for f in python.frames if isinstance(f.msg, p.Telemetry)]
    assert seqs[-1] - seqs[0] + 1 > len(seqs)  # the firmware dropped some (tel_seq gaps)


@pytest.mark.parametrize("baud", [1_000_000, 115200])
@pytest.mark.usefixtures("native")
def test_ground_truth_agrees(baud: int) -> None:
    python, _native = twins(lambda s: drive(s, 1000, ground_truth=1), baud=baud)
    truth = [f.msg for f in python.frames if isinstance(f.msg, p.GroundTruth)]
    assert len(truth) > 50 and any(t.normal_n > 0.0 and math.isfinite(t.x_m) for t in truth)


@pytest.mark.usefixtures("native")
def test_a_body_advanced_in_python_agrees() -> None:
    python, _native = twins(lambda s: drive(s, 500, ground_truth=1), model=LineModel())
    assert python.state()[1] != 0.0  # wheel 1 turned on its axle


@pytest.mark.usefixtures("native")
def test_falling_behind_real_time_shows_the_same() -> None:
    def behind(s: Twin) -> None:
        drive(s, 100, ms=300)
        s.link.device.fell_behind(0.3)  # type: ignore[attr-defined]
        s.run(100)

    python, _native = twins(behind)
    tel = [f.msg for f in python.frames if isinstance(f.msg, p.Telemetry)]
    assert any(t.flags & p.TelemetryFlag.CONTROL_OVERRUN for t in tel)


@pytest.mark.usefixtures("native")
def test_the_python_port_is_chosen_without_the_native_device(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from sim_backend.transports.options import SimOptions

    assert isinstance(SimOptions().build_link().device, NativeDevice)
    monkeypatch.setenv("ECCBRIDGE_DEVICE_NATIVE", "0")
    assert isinstance(SimOptions().build_link().device, VirtualDevice)
    assert isinstance(virtual_device(config=DeviceConfig(trace=True)), VirtualDevice)


@pytest.mark.parametrize("per_tick", [False, True], ids=["batches", "tick-by-tick"])
@pytest.mark.usefixtures("native")
def test_settings_and_their_eeprom_agree(per_tick: bool) -> None:
    python, native = twins(settings_script, per_tick=per_tick)
    assert count(python, is_event(p.EventCode.SETTINGS_SAVED)) == 3
    assert python.eeprom.data[0] == 1 and python.eeprom.writes > 40  # the record was stored

    def boot(s: Twin) -> None:  # a new device on the same EEPROM: the rig's settings at boot
        s.send(p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH))
        s.send(p.SetSpeed(3, 8.0, 6.0))
        s.run(400)

    again, _ = twins(boot, eeproms=(python.eeprom, native.eeprom), per_tick=per_tick)
    hello = next(f.msg for f in again.frames if isinstance(f.msg, p.HelloReply))
    assert (hello.settings, hello.counts_per_rev) == (0, RIG.counts_per_rev)
    assert count(again, lambda f: isinstance(f.msg, p.Telemetry)) >= 15  # its boot rate


def test_the_eeprom_file_is_saved_after_a_write(native: None, tmp_path: Any) -> None:
    path = tmp_path / "eeprom.bin"
    s = Twin(True, eeprom=Eeprom(path))
    s.raw(b"\0")
    s.send(RIG)
    s.run(300)
    assert path.read_bytes() == bytes(s.eeprom.data) and s.eeprom.data[0] == 1


@pytest.mark.usefixtures("native")
def test_the_sync_output_agrees() -> None:
    def sync(s: Twin) -> None:
        s.send(p.SetSync(1, 0x1234))
        drive(s, 500, ground_truth=1, ms=2000)
        s.send(p.SetSync(0, 0))
        s.run(100)

    python, _native = twins(sync)
    edges = python.state()[-1]
    assert len(edges) > 10 and edges[0][1] is True
    truth = [f.msg.sync_led for f in python.frames if isinstance(f.msg, p.GroundTruth)]
    assert set(truth) == {0, 1}
    assert count(python, is_event(p.EventCode.SYNC_EDGE)) == len(edges)
