"""The virtual device's firmware logic against the firmware itself, compiled with g++.

A session of the virtual device (closed-loop speed control on the model's physics, every profile
kind, the emergency stop, the watchdog, retransmissions, bad frames, a stalled receive ring) is
recorded call by call (``DeviceConfig(trace=True)``) and replayed through the sketch's own C++
logic (``tests/cpp_sim/device_replay.cpp`` linked with control, profile, motion, report, device,
commands and protocol from ``firmware/arduino/eccbridge``). Every byte the firmware sends and
every duty it computes must equal the Python port's, bit for bit. A difference names the first
call where the two part, which is where the port and the sketch disagree.
"""

from __future__ import annotations

import math
import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest
from sketch_sources import LOGIC, SKETCH
from toolcheck import require_tool

from eccbridge import protocol as p
from sim_backend.device import firmware as fw
from sim_backend.device.core import DeviceConfig, VirtualDevice
from sim_backend.device.eeprom import Eeprom
from sim_backend.device.firmware import control
from sim_backend.faults import FaultConfig
from sim_backend.transports.link import SimLink

HARNESS = Path(__file__).parent / "cpp_sim" / "device_replay.cpp"


@pytest.fixture(scope="module")
def replay_bin(tmp_path_factory: pytest.TempPathFactory) -> Path:
    gxx = require_tool("g++")
    out = tmp_path_factory.mktemp("replay") / "device_replay"
    cmd = [gxx, "-std=c++11", "-O1", "-Wall", "-Wextra", "-Werror", f"-I{SKETCH}", str(HARNESS)]
    cmd += [str(source) for source in LOGIC] + ["-o", str(out), "-lm"]
    result = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert result.returncode == 0, f"{' '.join(cmd)}\n{result.stderr}"
    return out


class Session:
    """A lockstep link to a traced virtual device that identifies as the firmware would."""

    def __init__(self, faults: FaultConfig | None = None, eeprom: Eeprom | None = None) -> None:
        def factory() -> VirtualDevice:
            dev = VirtualDevice(
                config=DeviceConfig(trace=True, rx_drain_ms=faults.rx_drain_ms if faults else 0.0),
                eeprom=eeprom,
            )
            # HELLO_REPLY as the sketch's (the board id and capabilities are the simulator's own)
            dev.fw.board = 1
            dev.fw.capabilities = fw.CAPABILITIES_FW
            return dev

        self.link = SimLink(factory, baud=fw.BAUD, faults=faults)
        self.decoder = p.StreamDecoder()
        self.frames: list[p.Frame] = []
        self.seq = 0

    @property
    def device(self) -> VirtualDevice:
        dev = self.link.device
        assert isinstance(dev, VirtualDevice)
        return dev

    def send(self, msg: p.Message, seq: int | None = None, flags: int = 0) -> int:
        if seq is None:
            self.seq = (self.seq + 1) & 0xFFFF
            seq = self.seq
        self.link.host_write(p.encode(msg, seq, flags))
        return seq

    def raw(self, data: bytes) -> None:
        self.link.host_write(data)

    def run(self, ms: int, heartbeat_ms: int | None = 100) -> None:
        for i in range(ms):
            if heartbeat_ms and i % heartbeat_ms == heartbeat_ms - 1:
                self.send(p.Heartbeat())
            self.link.advance(1)
        self.frames += self.decoder.feed(self.link.host_read())

    def upload(
        self, wheel: int, kind: int, pts: list[tuple[float, float]], opts: int, duration: float
    ) -> None:
        self.send(p.ProfileBegin(wheel, kind, len(pts), opts, duration))
        self.run(5)
        for i in range(0, len(pts), 6):
            self.send(p.profile_data(wheel, i, pts[i : i + 6]))
            self.run(8)

    def count(self, pred: Callable[[p.Frame], bool]) -> int:
        return sum(1 for f in self.frames if pred(f))


def script(s: Session) -> None:
    """A session that walks through every part of the firmware's logic."""
    pk, po = p.ProfileKind, p.ProfileOption
    s.raw(b"\0")
    s.send(p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH))
    s.run(5)
    s.send(p.SetWatchdog(300))
    s.run(5)
    s.send(p.SetTelemetry(500, 0))
    s.run(5)
    s.send(p.SetSpeed(3, 10.0, -6.0))  # closed loop on the physics, both wheels
    s.run(800)
    s.send(p.SetPid(1, 0.12, 1.5, 0.002, 0.05))  # with a derivative term
    s.run(5)
    s.send(p.SetSpeed(1, 14.0, 0.0))
    s.run(400)
    s.send(p.SetSpeed(2, 0.0, 40.0))  # out of reach: saturation and anti-windup
    s.run(400)
    s.send(p.SetDuty(3, 0.7, -0.3))
    s.run(300)
    s.send(p.SetSpeed(1, 5.0, 0.0))  # bumpless from open loop
    s.run(300)
    s.send(p.ResetEncoders(3))  # while turning
    s.run(50)
    s.upload(0, pk.SPEED_TIME, [(0.0, 4.0), (0.2, 9.0), (0.35, 2.0)], po.REPEAT, 1.0)
    s.upload(1, pk.DUTY_ANGLE, [(0.0, 0.5), (1.5, 0.9), (3.5, 0.2), (5.0, 0.6)], po.HOLD, 0.8)
    s.send(p.ProfileStart(3))
    s.run(1200)
    s.upload(0, pk.SPEED_ANGLE, [(0.5 * i, 6.0 + 2.0 * math.sin(i)) for i in range(12)], 0, 2.0)
    s.upload(1, pk.DUTY_TIME, [(0.0, 0.0), (0.1, 0.8), (0.25, -0.4)], 0, 0.2)
    s.send(p.ProfileStart(3))
    s.run(600)
    s.upload(1, pk.DUTY_TIME, [(0.0, 0.3), (0.0004, 0.6)], po.REPEAT, 0.05)  # period < a tick
    s.send(p.ProfileStart(2))
    s.run(100)
    s.send(p.Estop())  # aborts the angle profile of wheel 0
    s.run(20)
    s.send(p.SetDuty(1, 0.2, 0.0))  # refused: latched
    s.run(20)
    s.send(p.ClearEstop())
    s.run(20)
    seq = s.send(p.SetDuty(1, 0.4, 0.0))
    s.run(20)
    s.send(p.SetDuty(1, 0.4, 0.0), seq=seq, flags=p.HeaderFlag.RETRANSMIT)  # dedup
    s.run(20)
    for bad in (
        p.SetDuty(0, 0.0, 0.0),
        p.SetSpeed(1, math.nan, 0.0),
        p.SetPid(3, 1.0, -1.0, 0, 0),
        p.SetWatchdog(20),
        p.SetTelemetry(100, 2),
        p.ProfileBegin(0, 7, 3, 0, 0.0),
        p.ProfileBegin(0, 0, 99, 0, 0.0),
        p.ProfileBegin(0, 0, 3, 8, 0.0),
        p.profile_data(0, 4, [(0.0, 0.0)]),
        p.ProfileBegin(0, 0, 3, 0, 0.0),
        p.ProfileStart(1),
    ):
        s.send(bad)
        s.run(10)
    s.raw(b"\x11\x22\x33\0" + p.encode_raw(0x3F, 1, 0, b"") + p.encode_raw(0x03, 2, 0, b"\1"))
    s.run(20)
    s.send(p.Ack(1, 2, 0, 3))  # a device type sent to the device: E_UNKNOWN_TYPE
    s.run(20)
    s.send(p.Stop())
    s.run(600, heartbeat_ms=None)  # silence: the watchdog trips
    s.send(p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH))
    s.run(50)


RIG = p.SetSettings(
    1500, 0, 1, 0, 1, 400, 50, 0.12, 1.4, 0.001, 0.05, 0.09, 0.8, 0.0, 0.06, b"replay rig"
)
"""A record unlike the defaults: another encoder, wheel 1 wired backwards (both ways), gains."""


def settings_script(s: Session) -> None:
    """Settings: refused and accepted records, the background write, control on new settings."""
    s.raw(b"\0")
    s.send(p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH))
    s.send(p.SetTelemetry(100, 0))
    s.run(5)
    s.send(p.GetSettings())
    s.run(5)
    s.send(RIG._replace(watchdog_ms=20))  # refused: field 5
    s.run(5)
    s.send(RIG._replace(name=b"bad\x01name"))  # refused: field 15
    s.run(5)
    s.send(p.SetSpeed(3, 8.0, 6.0))
    s.run(200)
    s.send(RIG)  # stops the wheels, in force at once, stored over the next ~230 ms
    s.run(5)
    s.send(p.SetSpeed(3, 8.0, 6.0))  # on 1500 counts per turn, wheel 1 reversed
    s.run(600)
    s.send(p.GetSettings())
    s.run(5)
    s.send(p.ResetSettings())
    s.run(300)
    s.send(RIG)
    s.run(300)  # stored again: what the reboot test starts from


def replay(replay_bin: Path, trace: list[tuple[object, ...]]) -> list[str]:
    lines = []
    for entry in trace:
        op, *inputs, spaces, out = entry
        assert isinstance(spaces, tuple) and isinstance(out, bytes)
        args = [str(op)]
        for value in inputs:
            args.append(value.hex() or "-" if isinstance(value, bytes) else str(value))
        if op in ("T", "S"):
            args = args[:-2]  # outputs: the duties of T, the EEPROM byte written by S
        lines.append(" ".join(args) + " | " + " ".join(map(str, (len(spaces), *spaces))))
    result = subprocess.run(
        [str(replay_bin)], input="\n".join(lines) + "\n", capture_output=True, text=True,
        check=False, timeout=60,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return result.stdout.splitlines()


def expected(trace: list[tuple[object, ...]]) -> list[str]:
    lines = []
    for entry in trace:
        op, *inputs, _spaces, out = entry
        assert isinstance(out, bytes)
        line = f"{op} {out.hex() or '-'}"
        if op in ("T", "S"):
            line += f" {inputs[-2]} {inputs[-1]}"
        lines.append(line)
    return lines


def compare(replay_bin: Path, s: Session) -> None:
    trace = s.device.trace
    assert trace is not None
    got = replay(replay_bin, trace)
    want = expected(trace)
    assert len(got) == len(want)
    for i, (g, w) in enumerate(zip(got, want, strict=True)):
        if g != w:
            context = "\n".join(f"  {t!r:.160}" for t in trace[max(0, i - 3) : i + 1])
            pytest.fail(f"call {i} differs\n firmware: {g:.200}\n port:     {w:.200}\n{context}")


def test_session_matches_the_firmware_bit_for_bit(replay_bin: Path) -> None:
    s = Session()
    script(s)
    # The session did reach what it was written for (else the comparison proves little).

    def ev(code: int) -> int:
        return s.count(lambda f: isinstance(f.msg, p.Event) and f.msg.event == code)

    assert ev(p.EventCode.PROFILE_DONE) >= 3 and ev(p.EventCode.PROFILE_ABORTED) >= 1
    assert ev(p.EventCode.ESTOP) == 1 and ev(p.EventCode.HOST_TIMEOUT) == 1
    tel = [f.msg for f in s.frames if isinstance(f.msg, p.Telemetry)]
    assert any(t.flags & p.TelemetryFlag.SATURATED1 for t in tel)
    assert any(t.mode0 == p.WheelMode.PROFILE for t in tel)
    assert max(abs(t.w0_rad_s) for t in tel) > 8.0  # the physics turned the wheel
    nacks = {f.msg.error for f in s.frames if isinstance(f.msg, p.Nack)}
    assert nacks >= {1, 3, 4, 5, 6, 7, 8, 9}

    trace = s.device.trace
    assert trace is not None and len(trace) > 10_000
    compare(replay_bin, s)


def test_settings_session_matches_the_firmware(replay_bin: Path) -> None:
    s = Session()
    settings_script(s)
    assert sum(isinstance(f.msg, p.Event) and f.msg.event == p.EventCode.SETTINGS_SAVED
               for f in s.frames) == 3  # fmt: skip
    got = [f.msg for f in s.frames if isinstance(f.msg, p.Settings)]
    assert len(got) == 2 and got[1].record() == p.decode(p.encode(RIG, 0)).msg  # f32 on the wire
    refused = [f.msg.detail for f in s.frames if isinstance(f.msg, p.Nack)]
    assert refused == [5, 15]
    tel = [f.msg for f in s.frames if isinstance(f.msg, p.Telemetry)]
    # Wheel 1 reversed both ways: the setpoint is met with the motor driven backwards.
    assert any(abs(t.w1_rad_s - 6.0) < 1.0 and t.sp1_rad_s == 6.0 for t in tel)
    compare(replay_bin, s)


def test_boot_from_stored_settings_matches_the_firmware(replay_bin: Path) -> None:
    """A device booting from an EEPROM with a record, telemetry at its boot rate, then corrupt."""
    eeprom = Eeprom()
    first = Session(eeprom=eeprom)
    first.raw(b"\0")
    first.send(RIG)
    first.run(300)
    assert eeprom.data[0] == 1 and eeprom.writes > 40
    s = Session(eeprom=eeprom)  # the same EEPROM, a new device: the rig's settings at boot
    s.send(p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH))
    s.send(p.SetDuty(3, 0.6, 0.6))
    s.run(400)
    hello = next(f.msg for f in s.frames if isinstance(f.msg, p.HelloReply))
    assert (hello.settings, hello.counts_per_rev, hello.watchdog_ms) == (0, 1500, 400)
    assert sum(isinstance(f.msg, p.Telemetry) for f in s.frames) >= 15  # 50 Hz without asking
    compare(replay_bin, s)
    eeprom.data[10] ^= 0xFF  # a damaged record: the defaults, and the handshake says so
    c = Session(eeprom=eeprom)
    c.send(p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH))
    c.run(20)
    hello = next(f.msg for f in c.frames if isinstance(f.msg, p.HelloReply))
    assert (hello.settings, hello.counts_per_rev) == (p.SettingsStatus.CORRUPT, fw.ENCODER_CPR)
    compare(replay_bin, c)


def test_stalled_receive_ring_matches_the_firmware(replay_bin: Path) -> None:
    s = Session(FaultConfig(rx_drain_ms=15.0))
    s.raw(b"\0")
    s.send(p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH))
    s.run(20)
    s.send(p.SetTelemetry(100, 0))
    s.run(20)
    # A burst the stalled loop cannot take: the ring overflows, frames are cut, the ESTOP shadow
    # still sees every byte.
    for i in range(4):
        s.send(p.profile_data(0, 0, [(0.1 * i, 0.0)] * 6))
    s.send(p.Estop())
    s.run(100)
    assert s.device.rx_overflows > 0
    tel = [f.msg for f in s.frames if isinstance(f.msg, p.Telemetry)]
    assert tel[-1].rx_overflows > 0 and tel[-1].flags & p.TelemetryFlag.ESTOP
    compare(replay_bin, s)


def test_the_replay_catches_a_wrong_port(replay_bin: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A one-ulp change in the port's speed scale must show up: the comparison can fail."""
    exact = control.CountScale.set

    def one_ulp_off(self: control.CountScale, counts_per_rev: int) -> None:
        exact(self, counts_per_rev)
        self.speed_scale = math.nextafter(self.speed_scale, 1.0)

    monkeypatch.setattr(control.CountScale, "set", one_ulp_off)
    s = Session()
    s.raw(b"\0")
    s.send(p.SetTelemetry(100, 0))
    s.send(p.SetSpeed(1, 10.0, 0.0))
    s.run(300)
    trace = s.device.trace
    assert trace is not None
    assert replay(replay_bin, trace) != expected(trace)
