"""`eccbridge tune`: the step metrics, the gains, and a tuned loop that beats the defaults on a
rig with a different motor line, on the virtual device and on the firmware in simavr."""

from __future__ import annotations

import json
import math
import struct
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from eccbridge.bringup import tune
from eccbridge.cli import main
from eccbridge.rig import Rig

sys.path.insert(0, str(Path(__file__).resolve().parent / "conformance"))
from backends import firmware_elf

MOTOR_LINE = "model=line&M0_n_m=0.6&k_n_m_s=0.04"
"""A stronger, lossier motor than Table 3's (0.341 N m, 0.020): 15 rad/s per duty instead of 17,
and the firmware's default gains (made for Table 3) leave the step 9 % short of its target."""
QUICK = tune.TuneSettings(hold_s=1.0, step_hold_s=2.5)


def _f32(x: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", x))[0])


def test_revolution_average_removes_the_swing_within_a_revolution() -> None:
    period, w = 0.5, 4 * math.pi  # one revolution in 0.5 s, and a swing of +-3 rad/s
    t = [i * 0.005 for i in range(400)]
    theta = [w * x + 3 * period / (2 * math.pi) * math.sin(2 * math.pi * x / period) for x in t]
    mean = tune.revolution_average(t, theta, period)
    assert all(math.isnan(m) for m, x in zip(mean, t, strict=True) if x < period)
    assert max(abs(m - w) for m in mean if math.isfinite(m)) < 1e-6


def test_judge_a_first_order_step() -> None:
    t = [i * 0.01 for i in range(300)]
    mean = [10 + 2 * (1 - math.exp(-x / 0.2)) for x in t]
    m = tune.judge(t, mean, mean, 10.0, 12.0)
    # into +-5 % of 12 (0.6) when 2 exp(-t/0.2) <= 0.6: t = 0.2 ln(2/0.6) = 0.241 s
    assert m.overshoot_pct == 0.0 and m.settling_s == pytest.approx(0.241, abs=0.011)
    assert m.within_bounds
    overshooting = tune.judge(t, [12 + math.exp(-x) * math.sin(9 * x) for x in t], mean, 10.0, 12.0)
    assert overshooting.overshoot_pct > tune.MAX_OVERSHOOT_PCT and not overshooting.within_bounds
    assert tune.better(m, overshooting) and not tune.better(overshooting, m)


def test_kp_is_capped_by_gravity_swing_and_the_duty_left() -> None:
    plant = tune.Plant(20.0, -5.0, 0.2, (15.0, 12.0), (1.0, 0.8), swing_rad_s=5.0)
    gains = tune.compute_gains(plant)
    lam = 2 * math.pi / 12.0  # one revolution at the slower speed (tau is shorter)
    assert gains.ki == pytest.approx(1 / (20.0 * lam)) and gains.kff == pytest.approx(1 / 20.0)
    assert gains.kp == pytest.approx(0.5 * (1 - 0.9) / 5.0)
    calm = tune.compute_gains(tune.Plant(20.0, -5.0, 0.2, (15.0, 12.0), (1.0, 0.8), 0.0))
    assert calm.kp == pytest.approx(0.2 / (20.0 * lam))


def test_the_command_on_the_virtual_device_beats_the_defaults_and_saves(tmp_path: Path) -> None:
    url = f"sim://?lockstep=1&{MOTOR_LINE}&eeprom={tmp_path / 'ee'}"
    svg = tmp_path / "tune.svg"
    args = ["tune", url, "--wheel", "0", "--hold", "1", "--step-hold", "2.5", "--json"]
    out = CliRunner().invoke(main, [*args, "--svg", str(svg)])
    assert out.exit_code == 0, out.output
    doc = json.loads(out.stdout)
    before, tuned = doc["steps"]["before"], doc["steps"]["tuned"]
    assert not before["within_bounds"] and tuned["within_bounds"], doc["steps"]
    assert tuned["overshoot_pct"] <= tune.MAX_OVERSHOOT_PCT
    assert tuned["settling_s"] is not None and tuned["settling_s"] <= tune.MAX_SETTLING_S
    assert abs(tuned["final_error_pct"]) < abs(before["final_error_pct"])
    assert before["saturated_share"] > 0.2 > tuned["saturated_share"]
    assert doc["saved"] is True
    text = svg.read_text()
    assert text.startswith("<svg") and "tuned: kp=" in text and "revolution-averaged" in text
    with Rig.open(url) as rig:  # booted again from the EEPROM file
        record = rig.get_settings()
    assert record.ki0 == _f32(doc["tuned"]["ki"]) and record.kff0 == _f32(doc["tuned"]["kff"])
    assert record.ki1 == _f32(tune.DEFAULT_GAINS.ki)  # the other wheel untouched


def test_the_firmware_in_simavr_tuned_beats_the_defaults() -> None:
    with Rig.open(f"sim://?firmware={firmware_elf()}&lockstep=1&{MOTOR_LINE}") as rig:
        rig.set_telemetry(100)
        result = tune.run_tune(rig, 0, QUICK)
        record = rig.get_settings()
    d = tune.DEFAULT_GAINS
    assert result.before == tune.Gains(_f32(d.kp), _f32(d.ki), _f32(d.kd), _f32(d.kff))
    assert result.tuned_step.within_bounds and not result.before_step.within_bounds
    assert tune.better(result.tuned_step, result.before_step) and result.saved
    assert (record.kp0, record.ki0, record.kff0) == tuple(
        _f32(v) for v in (result.tuned.kp, result.tuned.ki, result.tuned.kff)
    )


def test_a_wheel_that_does_not_turn_is_a_rig_fault_exit_8() -> None:
    out = CliRunner().invoke(
        main, ["tune", "sim://?lockstep=1&model=line&wiring=stall1", "--wheel", "1", "--hold", "1"]
    )
    assert out.exit_code == 8, out.output
    assert out.stderr.strip().splitlines()[-1].startswith("eccbridge: error: wheel 1 does not turn")


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--duties", "1,x"], "two duties A,B"),
        (["--duties", "1,-0.9"], "same sign"),
        (["--svg", "/nonexistent/dir/t.svg"], "--svg: no directory"),
    ],
)
def test_bad_options_are_one_line_and_exit_2(args: list[str], words: str) -> None:
    out = CliRunner().invoke(main, ["tune", "sim://?lockstep=1&model=line", "--wheel", "0", *args])
    assert out.exit_code == 2, out.output
    assert words in out.stderr and len(out.stderr.strip().splitlines()) == 1
