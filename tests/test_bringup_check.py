"""`eccbridge check` finds and names every injectable wiring fault, on both simulated devices."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from eccbridge.bringup.check import CheckResult, run_check
from eccbridge.cli import main
from eccbridge.rig import Rig

sys.path.insert(0, str(Path(__file__).resolve().parent / "conformance"))
from backends import firmware_elf

# wiring fault -> (failing item, words its detail or advice must contain); None: all pass.
FAULTS: dict[str, tuple[str, str] | None] = {
    "": None,
    "swap_ab0": ("wheel 0 direction", "encoder 0 counts backwards"),
    "swap_ab1": ("wheel 1 direction", "encoder 1 counts backwards"),
    "reverse_motor0": ("wheel 0 direction", "0"),
    "motors_swapped": ("wheel 0 wiring", "swapped"),
    "encoders_swapped": ("wheel 1 wiring", "swapped"),
    "dead_a1": ("wheel 1 encoder", "one channel of encoder 1 is dead"),
    "dead_b0": ("wheel 0 encoder", "one channel of encoder 0 is dead"),
    "stall0": ("wheel 0 motor", "motor 0 is stalled"),
    "stall1": ("wheel 1 motor", "motor 1 is stalled"),
}


def _check(url: str) -> CheckResult:
    with Rig.open(url) as rig:
        return run_check(rig)


def _assert_named(result: CheckResult, expected: tuple[str, str] | None) -> None:
    failed = {i.name: i for i in result.items if i.status == "fail"}
    if expected is None:
        assert result.passed, [i.line() for i in result.items]
        return
    name, words = expected
    assert name in failed, [i.line() for i in result.items]
    assert words in failed[name].detail + failed[name].advice
    others = [n for n in failed if n.split()[1] != name.split()[1]]
    if "swapped" not in words:  # crossing fails both wheels; every other fault only its own
        assert not others, [i.line() for i in result.items]


@pytest.mark.parametrize("fault", list(FAULTS))
def test_the_virtual_device(fault: str) -> None:
    result = _check(f"sim://?lockstep=1&model=line&wiring={fault}")
    _assert_named(result, FAULTS[fault])
    assert {i.name for i in result.items} >= {"handshake", "telemetry", "watchdog"}
    assert next(i for i in result.items if i.name == "watchdog").status == "pass"


def test_the_simulator_truth_tells_motor_from_encoder_faults() -> None:
    motor = _check("sim://?lockstep=1&model=line&wiring=reverse_motor0")
    encoder = _check("sim://?lockstep=1&model=line&wiring=swap_ab0")
    assert motor.fixes == {"motor0_reverse": 1} and encoder.fixes == {"enc0_reverse": 1}
    both = _check("sim://?lockstep=1&model=line&wiring=reverse_motor0,swap_ab0")
    item = next(i for i in both.items if i.name == "wheel 0 direction")
    assert item.status == "fail" and "both reversed" in item.detail
    assert both.fixes == {"motor0_reverse": 1, "enc0_reverse": 1}
    crossed = {
        f: next(
            i
            for i in _check(f"sim://?lockstep=1&model=line&wiring={f}").items
            if i.name == "wheel 0 wiring"
        )
        for f in ("motors_swapped", "encoders_swapped")
    }
    assert "motors are swapped" in crossed["motors_swapped"].detail
    assert "encoders are swapped" in crossed["encoders_swapped"].detail


@pytest.mark.parametrize("fault", ["", "swap_ab1", "motors_swapped", "dead_b0", "stall1"])
def test_the_firmware_in_simavr(fault: str) -> None:
    """The real firmware sends no truth: the counts alone must still name each fault."""
    result = _check(f"sim://?firmware={firmware_elf()}&lockstep=1&wiring={fault}")
    _assert_named(result, FAULTS[fault])
    assert next(i for i in result.items if i.name == "watchdog").status == "pass"
    if fault == "motors_swapped":
        item = next(i for i in result.items if i.name == "wheel 0 wiring")
        assert "cannot tell which" in item.detail and "watch which wheel turns" in item.advice


def test_the_command_prints_an_item_a_line_and_fails_with_exit_8() -> None:
    runner = CliRunner()
    ok = runner.invoke(main, ["check", "sim://?lockstep=1&model=line"])
    assert ok.exit_code == 0, ok.output
    lines = ok.stdout.splitlines()
    assert lines[0].startswith("PASS  handshake") and all(
        line[:4] in ("PASS", "WARN") for line in lines
    )
    bad = runner.invoke(main, ["check", "sim://?lockstep=1&model=line&wiring=stall1"])
    assert bad.exit_code == 8
    assert "FAIL  wheel 1 motor" in bad.stdout
    assert bad.stderr.strip().splitlines()[-1].startswith("eccbridge: error:")
    doc = json.loads(
        runner.invoke(
            main, ["check", "sim://?lockstep=1&model=line&wiring=swap_ab0", "--json"]
        ).stdout
    )
    assert doc["passed"] is False and doc["fixes"] == {"enc0_reverse": 1} and not doc["written"]
    assert any(i["status"] == "fail" and i["name"] == "wheel 0 direction" for i in doc["items"])


def _fix_then_check(url: str) -> tuple[dict[str, Any], str]:
    """``check --fix --json`` on a rig whose EEPROM is a file, then a plain ``check`` on the same
    rig booted again from that file: the first run's document and the second run's output."""
    runner = CliRunner()
    fixed = runner.invoke(main, ["check", url, "--fix", "--json"])
    assert fixed.exit_code == 0, fixed.output
    again = runner.invoke(main, ["check", url])
    assert again.exit_code == 0, again.output
    return json.loads(fixed.stdout), again.stdout


def test_fix_writes_the_polarities_and_the_rig_then_passes(tmp_path: Path) -> None:
    """A reversed motor and swapped encoder channels: --fix writes motor0_reverse and
    enc1_reverse, the check run again passes, and so does a later check of the rebooted rig."""
    url = f"sim://?lockstep=1&model=line&wiring=reverse_motor0,swap_ab1&eeprom={tmp_path / 'ee'}"
    doc, again = _fix_then_check(url)
    assert doc["written"] == {"motor0_reverse": 1, "enc1_reverse": 1}
    assert doc["passed"] is True and doc["before_fix"] is not None
    failed_before = {i["name"] for i in doc["before_fix"] if i["status"] == "fail"}
    assert failed_before == {"wheel 0 direction", "wheel 1 direction"}
    assert "FAIL" not in again
    with Rig.open(url) as rig:
        record = rig.get_settings()
    assert (record.motor0_reverse, record.enc1_reverse) == (1, 1)
    assert (record.enc0_reverse, record.motor1_reverse) == (0, 0)


def test_fix_on_a_rig_whose_settings_were_wrong_flips_them_back(tmp_path: Path) -> None:
    """Correct wires but enc0_reverse=1 stored: the fix is enc0_reverse = 0, not 1."""
    url = f"sim://?lockstep=1&model=line&eeprom={tmp_path / 'ee'}"
    with Rig.open(url) as rig:
        rig.update_settings({"enc0_reverse": True})
    doc, _ = _fix_then_check(url)
    assert doc["fixes"] == {"enc0_reverse": 0}


def test_fix_on_the_firmware_in_simavr(tmp_path: Path) -> None:
    """Without truth a reversed motor looks like a reversed encoder: the fix flips the encoder,
    which makes the counts follow the duty (the advice names the motor alternative)."""
    url = (
        f"sim://?firmware={firmware_elf()}&lockstep=1&wiring=swap_ab0,reverse_motor1"
        f"&eeprom={tmp_path / 'ee'}"
    )
    doc, again = _fix_then_check(url)
    assert doc["written"] == {"enc0_reverse": 1, "enc1_reverse": 1}
    advice = next(i["advice"] for i in doc["before_fix"] if i["name"] == "wheel 1 direction")
    assert "motor1_reverse = 1" in advice
    assert "PASS  wheel 1 direction" in again and "FAIL" not in again
