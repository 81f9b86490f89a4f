"""The simulated rig's body (``sim_backend.device.body``): planar by default, or the 1-D line.

Through the ``sim://`` URL: wheel 1 turns the planar body (it did not move the 1-D model's body);
the paper's ``forth`` run gives the same displacement with both models; the ``model`` option and
its parameter names are checked; the firmware in simavr runs on the same body.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest
import serial

import sim_backend.transports  # noqa: F401  (registers sim://)
from eccbridge import protocol as p
from eccbridge.errors import UsageError
from sim_backend.device.body import LineBody, LineModel, PlanarBody, PlanarModel
from sim_backend.transports.options import parse_url

sys.path.insert(0, str(Path(__file__).parent / "conformance"))
from backends import firmware_elf
from forth_run import run


def truth_of_wheel_1_run(url: str, duty1: float, ms: int) -> list[p.GroundTruth]:
    """Ground truth (100 Hz) of wheel 1 at ``duty1`` for ``ms`` of device time, via ``url``."""
    port = serial.serial_for_url(url, timeout=0.01)
    try:
        dec = p.StreamDecoder()
        port.write(p.encode(p.SetTelemetry(100, 1), 1))
        port.write(p.encode(p.SetDuty(2, 0.0, duty1), 2))
        truth: list[p.GroundTruth] = []
        for i in range(ms // 10):  # lockstep: each read of 10 ms runs 10 ticks
            port.write(p.encode(p.Heartbeat(), 3 + i))
            frames = dec.feed(port.read(4096))
            truth += [f.msg for f in frames if isinstance(f.msg, p.GroundTruth)]
        return truth
    finally:
        port.close()


def test_wheel_1_turns_the_planar_body() -> None:
    truth = truth_of_wheel_1_run("sim://?lockstep=1", 1.0, 300)
    assert len(truth) > 20
    # the transversal eccentric at full duty: the case turns (heading) and shifts sideways
    assert max(abs(g.theta_rad) for g in truth) > 1e-3
    assert max(abs(g.y_m) for g in truth) > 1e-5
    assert max(abs(g.phi1_rad) for g in truth) > 0.5  # the wheel itself turned
    assert max(abs(g.phi0_rad) for g in truth) < 0.1  # wheel 0 only sways with the case
    assert {g.contact for g in truth} <= {0, 1, 2}


def test_wheel_1_leaves_the_line_body_alone() -> None:
    truth = truth_of_wheel_1_run("sim://?lockstep=1&model=line", 1.0, 300)
    assert len(truth) > 20 and max(abs(g.phi1_rad) for g in truth) > 0.5
    assert all(g.x_m == g.y_m == g.theta_rad == g.wz_rad_s == 0.0 for g in truth)


def test_forth_gives_the_same_displacement_with_both_models(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    planar, _rows = run("sim://?lockstep=1", tmp_path / "planar.csv", monkeypatch)
    line, _rows = run("sim://?lockstep=1&model=line", tmp_path / "line.csv", monkeypatch)
    assert isinstance(planar.body, PlanarBody) and isinstance(line.body, LineBody)
    assert planar.model_error is None and line.model_error is None
    tp, tl = planar.body.truth(), line.body.truth()
    print(f"forth: x planar {tp.x_m:.9f} m, line {tl.x_m:.9f} m, difference {tp.x_m - tl.x_m:.2e}")
    assert tl.x_m > 0.1  # "forth": towards +x
    # the same commands, the same encoder counts, the same motion: the planar model with the
    # transversal wheel still reproduces the 1-D model (measured: 1.4e-8 m of 0.193 m apart)
    assert abs(tp.x_m - tl.x_m) <= 1e-6 * abs(tl.x_m), (tp.x_m, tl.x_m)
    assert tp.y_m == tp.theta_rad == 0.0
    assert tp.phi0_rad == pytest.approx(tl.phi0_rad, abs=1e-3)


@pytest.mark.parametrize(("url", "fragment"), [
    ("sim://?model=round", "model: 'round' is not one of planar, line"),
    ("sim://?m_kg=1.5", "'m_kg' belongs to model=line"),
    ("sim://?model=line&cy_m=0.01", "'cy_m' belongs to model=planar"),
    ("sim://?model=line&nope=1", "unknown simulator option 'nope'"),
    ("sim://?cy_m=wide", "parameter cy_m: 'wide' is not a number"),
    ("sim://?a2_m=-1", "a2_m must be > 0"),
    ("sim://?model=line&w1_a_m=x", "parameter w1_a_m: 'x' is not a number"),
])  # fmt: skip
def test_model_and_its_parameters_are_checked(url: str, fragment: str) -> None:
    with pytest.raises(UsageError) as info:
        parse_url(url)
    text = str(info.value)
    assert fragment in text and "\n" not in text


def test_model_parameters_reach_the_body() -> None:
    planar = parse_url("sim://?mu=0.45&cy_m=0.01&m2_kg=0.4").model
    assert isinstance(planar, PlanarModel)
    assert (planar.params.mu, planar.params.cy_m, planar.params.m2_kg) == (0.45, 0.01, 0.4)
    line = parse_url("sim://?model=line&mu=0.45&m_kg=1.5&w1_a_m=0.03").model
    assert isinstance(line, LineModel)
    assert (line.params.mu, line.params.m_kg, line.axle.w1_a_m) == (0.45, 1.5, 0.03)


def test_param_file_holds_the_chosen_models_names(tmp_path: Path) -> None:
    from sim_backend.transports.options import from_items

    f = tmp_path / "p.toml"
    f.write_text("cy_m = 0.02\nmu = 0.4\n", encoding="utf-8")
    model = from_items([("mu", "0.35")], param_file=f).model
    assert isinstance(model, PlanarModel)
    assert (model.params.cy_m, model.params.mu) == (0.02, 0.35)  # the item wins over the file
    with pytest.raises(UsageError, match=r"parameter file .*'cy_m' belongs to model=planar"):
        from_items([("model", "line")], param_file=f)


def test_firmware_device_runs_on_the_planar_body() -> None:
    from sim_backend.avr.device import FirmwareDevice

    elf = firmware_elf()
    dev = FirmwareDevice(elf)
    try:
        assert isinstance(dev.body, PlanarBody)
        for _ in range(20):
            dev.step()
        assert dev.model_error is None and dev.body.truth().normal_n == pytest.approx(
            1.825 * 9.8, rel=1e-9
        )
    finally:
        dev.close()
    port = serial.serial_for_url(f"sim://?firmware={elf}&lockstep=1&model=line")
    try:
        assert isinstance(port.link.device.body, LineBody)  # type: ignore[attr-defined]
    finally:
        port.close()


def test_firmware_wheel_1_turns_the_planar_body() -> None:
    from sim_backend.avr.device import FirmwareDevice

    dev = FirmwareDevice(firmware_elf())
    try:
        for _ in range(20):  # boot
            dev.step()
        dev.feed(p.encode(p.SetDuty(2, 0.0, 1.0), 1))
        for i in range(300):
            if i % 50 == 0:
                dev.feed(p.encode(p.Heartbeat(), 2 + i))
            dev.step()
            dev.drain()
        g = dev.body.truth()
        assert abs(g.phi1_rad) > 0.5 and math.isfinite(g.theta_rad)
        assert abs(g.theta_rad) > 1e-3  # the sketch's motor output turned the case
        assert dev.counts[1] != 0
    finally:
        dev.close()
