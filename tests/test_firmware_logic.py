"""The firmware's control logic, built with the host's g++ and run from here.

The plain-C++ parts of the sketch (speed estimate, PID, profile executor, host watchdog, e-stop
latch, command handling and telemetry: everything in firmware/arduino/eccbridge that includes
no Arduino or AVR header) are compiled together with the unit tests of firmware/tests/ into one
program, with -Wall -Wextra -Werror. Each test below runs a group of those C++ tests by name;
their measured figures (step response, time to leave saturation, watchdog trip time) are printed
and shown by pytest on failure.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from sketch_sources import LOGIC, ROOT, SKETCH
from toolcheck import require_tool

UNIT = ROOT / "firmware" / "tests"
FLAGS = ["-std=c++11", "-O1", "-g", "-Wall", "-Wextra", "-Werror", "-Wshadow"]


def build(out: Path, defines: list[str]) -> Path:
    gxx = require_tool("g++")
    sources = list(LOGIC)
    sources += [*sorted(UNIT.glob("test_*.cpp")), UNIT / "support.cpp"]
    cmd = [gxx, *FLAGS, *defines, f"-I{SKETCH}", f"-I{UNIT}", "-o", str(out)]
    cmd += [*(str(s) for s in sources), "-lm"]
    result = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert result.returncode == 0, f"{' '.join(cmd)}\n{result.stdout}\n{result.stderr}"
    return out


@pytest.fixture(scope="module")
def host_tests(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build(tmp_path_factory.mktemp("fw_logic") / "host_tests", [])


def run(binary: Path, name_filter: str = "") -> str:
    cmd = [str(binary), *([name_filter] if name_filter else [])]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    out = result.stdout + result.stderr
    assert result.returncode == 0, out
    assert " 0 failed checks" in out, out
    return out


def count_run(output: str) -> int:
    last = [line for line in output.splitlines() if line.endswith("failed checks")][-1]
    return int(last.split()[0])


# Groups of C++ tests (substring of their names) -> what the issue asks of each.
GROUPS = {
    "pid_step_response": "PID step response against the paper's motor settles, overshoot <= 5%",
    "wind": "anti-windup: after long saturation the output leaves it within a tick",
    "integrator": "integrator held while saturated and bounded to the duty range",
    "bumpless": "switch from open-loop duty to closed-loop speed without a duty jump",
    "derivative": "derivative on the measurement: no setpoint kick",
    "speed_estimate": "speed from a sliding window of counts, exact at constant speed",
    "wheel_angle": "angle = count mod cpr toward minus infinity",
    "host_watchdog": "watchdog trips at the configured time, +1 tick at most, never before",
    "estop": "emergency stop latches, refuses motion, holds until cleared",
    "boot_state": "motors off at boot until commanded",
    "hardware_watchdog": "MCU watchdog reset reported until HELLO",
    "profile": "profile executor: time tables, repeat, hold, angle wrap, chunk order errors",
    "telemetry": "telemetry rate rule, content, diagnostics, drops counted in tel_seq",
    "retransmission": "a retransmitted command is answered identically and not applied",
    "set_duty_and_speed": "value checks and error codes with field indices",
    "scheduler": "fixed-rate tick scheduler and overrun accounting",
    "pwm8": "8-bit PWM from the duty",
    "quadrature": "x4 quadrature decoding table",
    "codec": "byte-wise CRC, payload-size tables and the interrupt's ESTOP check vs references",
    "sync": "sync output: pattern from the seed, edges numbered and timed, on/off, flag",
    "settings": "settings record: defaults, checks, store, reboot, corrupt, migration, in force",
}


@pytest.mark.parametrize("group", list(GROUPS))
def test_firmware_logic_group(host_tests: Path, group: str) -> None:
    out = run(host_tests, group)
    assert count_run(out) >= 1, f"no C++ test matches {group!r} ({GROUPS[group]})"


def test_firmware_logic_all(host_tests: Path) -> None:
    """Every C++ test at once (the groups above are a view of these)."""
    out = run(host_tests)
    assert count_run(out) >= 40


def test_firmware_logic_uno_and_fast_line_configurations(tmp_path: Path) -> None:
    """The same logic with the Uno's 16 profile points and the 1 Mbaud telemetry cap."""
    binary = build(
        tmp_path / "host_tests_variant",
        ["-DECCB_MAX_PROFILE_POINTS=16", "-DECCB_BAUD=1000000UL"],
    )
    out = run(binary)
    assert count_run(out) >= 40
