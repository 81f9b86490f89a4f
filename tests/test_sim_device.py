"""The virtual device as a simulated rig: it reproduces the model, reports only what the firmware
could see, adds ground truth when asked; with ``model=line`` wheel 1 has its own dynamics on a fixed
axle (no effect on the body). The planar body itself: ``test_sim_device_body.py``.
"""

from __future__ import annotations

import csv
import io
import itertools
import math
import threading

import pytest
import serial
from click.testing import CliRunner

import sim_backend.transports  # noqa: F401  (registers sim://)
from eccbridge import protocol as p
from eccbridge.cli import main
from eccbridge.errors import UsageError
from sim_backend.device import firmware as fw
from sim_backend.device.body import LineModel, PlanarModel
from sim_backend.device.core import VirtualDevice
from sim_backend.device.native_device import NativeDevice
from sim_backend.model.encoder import Encoder
from sim_backend.transports.protocol_sim import Serial as SimSerial
from sim_backend.transports.protocol_sim import SimUrlError

TAU = 2.0 * math.pi


def frames_of(dev: VirtualDevice, dec: p.StreamDecoder) -> list[p.Frame]:
    return dec.feed(dev.drain())


def run(
    dev: VirtualDevice, ticks: int, dec: p.StreamDecoder, heartbeat: int = 100
) -> list[p.Frame]:
    out: list[p.Frame] = []
    for i in range(ticks):
        if i % heartbeat == 0:
            dev.feed(p.encode(p.Heartbeat(), 1000 + i % 60000))
        dev.step()
        out += frames_of(dev, dec)
    return out


def simulate_csv(duration_s: float, rate_hz: int) -> list[dict[str, str]]:
    """``eccbridge simulate``'s own output, run through the CLI."""
    result = CliRunner().invoke(
        main, ["simulate", "--duration", str(duration_s), "--rate", str(rate_hz), "--csv", "-"]
    )
    assert result.exit_code == 0, result.output
    return list(csv.DictReader(io.StringIO(result.stdout)))


def test_duty_one_on_wheel_0_reproduces_eccbridge_simulate() -> None:
    duration_s, rate = 3.0, 1000
    rows = simulate_csv(duration_s, rate)
    dev = VirtualDevice()  # Table 3, 115200 baud: ground truth at the line's pace
    dec = p.StreamDecoder()
    dev.feed(p.encode(p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH), 1))
    dev.feed(p.encode(p.SetTelemetry(1000, 1), 2))
    granted = [f.msg.value for f in frames_of(dev, dec) if isinstance(f.msg, p.Ack)]
    assert granted and granted[0] > 0
    run(dev, 37, dec)  # some idle ticks first: the model's time 0 is when the duty starts
    k0 = dev.ticks
    dev.feed(p.encode(p.SetDuty(1, 1.0, 0.0), 3))
    frames = run(dev, int(duration_s * rate), dec)
    truth = [f.msg for f in frames if isinstance(f.msg, p.GroundTruth)]
    tel = {f.msg.t_us: f.msg for f in frames if isinstance(f.msg, p.Telemetry)}
    assert len(truth) > 100
    enc = Encoder(fw.ENCODER_CPR)
    worst_x = worst_count = 0.0
    for gt in truth:
        j = gt.t_us // 1000 - k0  # ticks since the duty started = rows of the 1 kHz CSV
        row = rows[j]
        assert float(row["t_s"]) == pytest.approx(j / rate, abs=1e-12)
        worst_x = max(worst_x, abs(gt.x_m - float(row["x_m"])))
        assert gt.phi0_rad == pytest.approx(float(row["phi_rad"]), abs=1e-5)
        assert gt.contact == (0 if row["mode"] == "stick" else 1)
        count = enc.counts(float(row["phi_rad"]))
        worst_count = max(worst_count, abs(tel[gt.t_us].enc0 - count))
        assert tel[gt.t_us].enc1 == 0  # nothing else moves
    assert worst_x < 1e-6  # same numbers (f32 on the wire: ~1e-8 m)
    assert worst_count <= 1  # within encoder quantisation
    assert abs(float(rows[-1]["x_m"])) > 0.01  # and the body did move


def test_telemetry_speed_is_estimated_from_counts_not_truth() -> None:
    dev = VirtualDevice()
    dec = p.StreamDecoder()
    dev.feed(p.encode(p.SetTelemetry(100, 1), 1))
    dev.feed(p.encode(p.SetDuty(1, 1.0, 0.0), 2))
    frames = run(dev, 1500, dec)
    scale = fw.SPEED_SCALE
    tel = [f.msg for f in frames if isinstance(f.msg, p.Telemetry)]
    assert any(t.w0_rad_s != 0.0 for t in tel)
    for t in tel:
        counts = t.w0_rad_s / scale  # a whole number of counts over the window
        assert counts == pytest.approx(round(counts), abs=1e-3)


def test_ground_truth_follows_each_telemetry_frame() -> None:
    dev = VirtualDevice()
    dec = p.StreamDecoder()
    dev.feed(p.encode(p.SetTelemetry(50, 1), 1))
    frames = run(dev, 300, dec)
    pairs = [
        (a.msg, b.msg) for a, b in itertools.pairwise(frames) if isinstance(a.msg, p.Telemetry)
    ]
    assert len(pairs) >= 10
    for tel, gt in pairs:
        assert isinstance(gt, p.GroundTruth) and gt.t_us == tel.t_us
        assert gt.normal_n == pytest.approx(1.825 * 9.8, rel=1e-6)  # at rest: the weight
    dev.feed(p.encode(p.SetTelemetry(50, 0), 2))
    later = run(dev, 200, dec)
    assert not [f for f in later if isinstance(f.msg, p.GroundTruth)]


def test_hello_reply_identifies_the_virtual_board() -> None:
    dev = VirtualDevice()
    dec = p.StreamDecoder()
    dev.feed(p.encode(p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH), 9))
    reply = next(f.msg for f in frames_of(dev, dec) if isinstance(f.msg, p.HelloReply))
    assert reply.board == p.Board.VIRTUAL
    assert reply.capabilities & p.Capability.GROUND_TRUTH
    assert not reply.capabilities & p.Capability.HW_WATCHDOG
    assert (reply.counts_per_rev, reply.control_rate_hz) == (fw.ENCODER_CPR, fw.CONTROL_RATE_HZ)
    assert (reply.baud, reply.max_telemetry_hz) == (115200, 164)


@pytest.mark.parametrize(("baud", "rate", "gt", "granted"), [
    (115200, 164, 0, 142),  # the firmware's rule: n = 7 -> 142 Hz
    (115200, 164, 1, 76),  # with ground truth: 116 bytes per tick, 80 % of the line
    (1000000, 500, 1, 500),
    (1000000, 1000, 0, 1000),
])  # fmt: skip
def test_ground_truth_lowers_the_rate_cap(baud: int, rate: int, gt: int, granted: int) -> None:
    from sim_backend.device.core import DeviceConfig

    dev = VirtualDevice(config=DeviceConfig(baud=baud))
    dec = p.StreamDecoder()
    dev.feed(p.encode(p.SetTelemetry(rate, gt), 1))
    ack = next(f.msg for f in frames_of(dev, dec) if isinstance(f.msg, p.Ack))
    assert ack.value == granted


def test_sim_only_and_firmware_only_refusals() -> None:
    dev = VirtualDevice()
    dec = p.StreamDecoder()
    dev.feed(p.encode(p.SetTelemetry(10, 2), 1))  # the firmware refuses ground_truth > 1
    dev.feed(p.encode(p.profile_data(1, 3, [(0.0, 0.0)]), 2))  # no PROFILE_BEGIN yet
    nacks = [f.msg for f in frames_of(dev, dec) if isinstance(f.msg, p.Nack)]
    assert [(n.error, n.detail) for n in nacks] == [(4, 1), (8, 3)]


def test_line_model_wheel_1_turns_on_its_own_axle_and_leaves_the_body_alone() -> None:
    dev = VirtualDevice(LineModel())
    dec = p.StreamDecoder()
    dev.feed(p.encode(p.SetTelemetry(50, 1), 1))
    dev.feed(p.encode(p.SetDuty(2, 0.0, 1.0), 2))
    frames = run(dev, 2000, dec)
    truth = [f.msg for f in frames if isinstance(f.msg, p.GroundTruth)]
    tel = [f.msg for f in frames if isinstance(f.msg, p.Telemetry)]
    assert all(g.x_m == 0.0 and g.vx_m_s == 0.0 and g.contact == 0 for g in truth)
    assert all(g.phi0_rad == 0.0 for g in truth)
    assert truth[-1].phi1_rad > 5 * TAU  # it spins over the top at full duty
    assert tel[-1].enc1 == Encoder(fw.ENCODER_CPR).counts(truth[-1].phi1_rad)
    late = [t.w1_rad_s for t in tel[-20:]]
    free_speed = 0.341 / 0.020
    # Below the motor's free speed (gravity on the 2.5 cm eccentric slows half of each turn).
    assert 0.7 * free_speed < sum(late) / len(late) < free_speed


# The planar body's transversal eccentric (0.5 kg at 4.3 cm) is heavier than the fixed axle's
# (0.25 kg at 2.5 cm): at full duty it averages about 9 rad/s, so it is held at 6 there.
@pytest.mark.parametrize(("model", "setpoint"), [(PlanarModel(), 6.0), (LineModel(), 12.0)])
def test_speed_control_holds_a_setpoint_on_the_physics(
    model: PlanarModel | LineModel, setpoint: float
) -> None:
    dev = VirtualDevice(model)
    dec = p.StreamDecoder()
    dev.feed(p.encode(p.SetTelemetry(100, 0), 1))
    dev.feed(p.encode(p.SetSpeed(2, 0.0, setpoint), 2))
    tel = [f.msg for f in run(dev, 3000, dec) if isinstance(f.msg, p.Telemetry)]
    late = [t.w1_rad_s for t in tel[-100:]]
    assert sum(late) / len(late) == pytest.approx(setpoint, abs=0.5)
    assert all(t.mode1 == p.WheelMode.SPEED and t.sp1_rad_s == setpoint for t in tel)
    assert dev.model_error is None


def test_estop_cuts_the_motor_in_the_interrupt_even_with_a_stalled_loop() -> None:
    from sim_backend.device.core import DeviceConfig

    dev = VirtualDevice(config=DeviceConfig(rx_drain_ms=50.0))
    dec = p.StreamDecoder()
    dev.feed(p.encode(p.SetDuty(1, 1.0, 0.0), 1))
    run(dev, 200, dec, heartbeat=10_000)
    assert dev.motor_duty[0] == 1.0
    dev.feed(b"\x55" * 70 + b"\0")  # fills the ring: the ESTOP's bytes are lost to the parser
    dev.feed(p.encode(p.Estop(), 2))
    assert dev.motor_duty == (0.0, 0.0)  # at the delimiter, before any tick or parse
    assert dev.estop_latched
    assert dev.rx_overflows > 0


def test_url_options_are_checked() -> None:
    for url in (
        "sim://?mu=-1",
        "sim://?nonsense=1",
        "sim://?corrupt_rate=2",
        "sim://?baud=0",
        "sim://?speed=0",
        "sim://?fault_dir=up",
        "sim://?lockstep=maybe",
        "sim://x/y",
    ):
        with pytest.raises(SimUrlError) as info:
            serial.serial_for_url(url)
        assert isinstance(info.value, UsageError) and isinstance(info.value, serial.SerialException)


def test_url_parameters_reach_the_model() -> None:
    url = "sim://?lockstep=1&model=line&mu=0.45&m_kg=1.5&w1_a_m=0.03&baud=500000"
    port = serial.serial_for_url(url)
    try:
        assert isinstance(port, SimSerial)
        dev = port.link.device
        assert isinstance(dev, VirtualDevice | NativeDevice) and isinstance(dev.model, LineModel)
        assert (dev.model.params.mu, dev.model.params.m_kg) == (0.45, 1.5)
        assert dev.model.axle.w1_a_m == 0.03
        port.timeout = 0.05
        port.write(p.encode(p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH), 1))
        replies = [f.msg for f in p.StreamDecoder().feed(port.read(200))]
        assert [m.max_telemetry_hz for m in replies if isinstance(m, p.HelloReply)] == [714]
    finally:
        port.close()


def test_real_time_url_runs_without_threads_and_closes_cleanly() -> None:
    before = threading.active_count()
    port = serial.serial_for_url("sim://?speed=20&baud=1000000", timeout=1.0)
    try:
        client = p.StreamDecoder()
        port.write(p.encode(p.SetTelemetry(500, 0), 1))
        got: list[p.Telemetry] = []
        beat = 0
        while len(got) < 200:
            got += [
                f.msg
                for f in client.feed(port.read(max(1, port.in_waiting)))
                if isinstance(f.msg, p.Telemetry)
            ]
            if len(got) >= beat + 20:  # a heartbeat every 40 ms of device time
                beat = len(got)
                port.write(p.encode(p.Heartbeat(), 2 + beat))
        got = got[:200]
        assert [t.tel_seq for t in got] == list(range(got[0].tel_seq, got[0].tel_seq + 200))
        span_s = (got[-1].t_us - got[0].t_us) / 1e6
        assert span_s == pytest.approx(199 / 500, rel=1e-6)  # device time, 500 Hz exactly
        assert not any(t.flags & p.TelemetryFlag.HOST_TIMEOUT for t in got)
        assert threading.active_count() == before
    finally:
        port.close()
    with pytest.raises(serial.SerialException):
        port.read(1)


def test_every_option_is_documented() -> None:
    from pathlib import Path

    from sim_backend.transports.options import MODEL_NAMES, OPTIONS

    doc = (Path(__file__).parents[1] / "docs" / "simulator.md").read_text()
    missing = [n for n in (*OPTIONS, *MODEL_NAMES) if f"| `{n}` |" not in doc]
    assert not missing
