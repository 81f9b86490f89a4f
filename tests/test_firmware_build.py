"""The firmware builds offline for the Uno and the Mega, warning-free and within its budget.

Runs ``make -C firmware/arduino`` (Debian's Arduino core, avr-gcc) into temporary build
directories and checks what the README promises: an ELF and a HEX, flash and static RAM each at
most 55% of the Uno's (the Makefile fails the build beyond that), warnings as errors in the
sketch's own files, and 1 Mbaud selectable at build time. Skips when the AVR toolchain or the
core is missing, unless ECCBRIDGE_REQUIRE_FIRMWARE_TOOLS=1 (CI), where it fails instead.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest
from toolcheck import REQUIRE_ENV, require_tool, tools_required

ROOT = Path(__file__).parents[1]
FW = ROOT / "firmware" / "arduino"
CORE = Path("/usr/share/arduino/hardware/arduino/avr/cores/arduino/Arduino.h")
SIZE_RE = re.compile(
    r"eccbridge (\w+): flash (\d+) of (\d+) bytes .*static RAM (\d+) of (\d+) bytes"
)
BUDGET = 0.55


def need_toolchain() -> None:
    for tool in ("make", "avr-gcc", "avr-g++", "avr-size", "avr-objcopy"):
        require_tool(tool)
    if not CORE.is_file():
        reason = f"Arduino core not found ({CORE}): apt-get install arduino-core-avr"
        if tools_required():
            pytest.fail(f"{reason} and {REQUIRE_ENV}=1", pytrace=False)
        pytest.skip(reason)


def make(*args: str) -> subprocess.CompletedProcess[str]:
    cmd = ["make", "-C", str(FW), "--no-print-directory", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)


def sizes(output: str) -> tuple[int, int, int, int]:
    match = SIZE_RE.search(output)
    assert match, output
    return int(match[2]), int(match[3]), int(match[4]), int(match[5])


@pytest.mark.parametrize("board", ["uno", "mega"])
def test_firmware_builds_within_budget(board: str, tmp_path: Path) -> None:
    need_toolchain()
    result = make(f"BOARD={board}", f"BUILD_DIR={tmp_path}")
    out = result.stdout + result.stderr
    assert result.returncode == 0, out
    flash, flash_max, ram, ram_max = sizes(out)
    print(out)
    assert flash <= BUDGET * flash_max, out
    assert ram <= BUDGET * ram_max, out
    if board == "uno":  # the budget is the Uno's
        assert (flash_max, ram_max) == (32256, 2048)
    elf = tmp_path / "eccbridge.elf"
    hex_file = tmp_path / "eccbridge.hex"
    assert elf.read_bytes()[:4] == b"\x7fELF"
    lines = hex_file.read_text().split()
    assert lines[0].startswith(":") and lines[-1] == ":00000001FF"


@pytest.mark.parametrize("board", ["uno", "mega"])
def test_firmware_keeps_constant_tables_out_of_ram(board: str, tmp_path: Path) -> None:
    """Static RAM is variables: no constant table copied from flash to RAM at boot.

    On the AVR, .rodata is part of .data (RAM). avr-gcc turns a dense switch into such a table
    (CSWTCH.*): proto_payload_size() once cost the Uno 112 bytes of RAM that way. Constant tables
    belong in PROGMEM; the few initialised variables the sketch may have fit in 16 bytes.
    """
    need_toolchain()
    result = make(f"BOARD={board}", f"BUILD_DIR={tmp_path}")
    assert result.returncode == 0, result.stdout + result.stderr
    elf = tmp_path / "eccbridge.elf"
    sections = subprocess.run(
        [require_tool("avr-size"), "-A", str(elf)], capture_output=True, text=True, check=True
    ).stdout
    data = next(int(ln.split()[1]) for ln in sections.splitlines() if ln.startswith(".data "))
    symbols = subprocess.run(
        [require_tool("avr-nm"), "-S", str(elf)], capture_output=True, text=True, check=True
    ).stdout
    tables = [ln for ln in symbols.splitlines() if "CSWTCH" in ln]
    assert tables == [], tables
    assert data <= 16, sections


def test_firmware_fixed_output_paths() -> None:
    need_toolchain()
    result = make("paths")
    assert result.returncode == 0, result.stderr
    assert f"elf {FW / 'build' / 'uno' / 'eccbridge.elf'}" in result.stdout
    assert f"hex {FW / 'build' / 'uno' / 'eccbridge.hex'}" in result.stdout


def test_firmware_budget_check_fails_the_build(tmp_path: Path) -> None:
    need_toolchain()
    result = make(f"BUILD_DIR={tmp_path}", "BUDGET_PCT=10")
    assert result.returncode != 0
    assert "over the 10% budget" in result.stderr


def test_firmware_warnings_are_errors(tmp_path: Path) -> None:
    need_toolchain()
    sketch = tmp_path / "eccbridge"
    shutil.copytree(FW / "eccbridge", sketch)
    with (sketch / "control.cpp").open("a") as f:
        f.write("\nstatic int eccb_unused_helper(int x) { return 1; }\n")
    result = make(f"SKETCH_DIR={sketch}", f"BUILD_DIR={tmp_path / 'build'}")
    assert result.returncode != 0
    assert "-Werror" in result.stderr or "error:" in result.stderr


def test_firmware_one_megabaud_build(tmp_path: Path) -> None:
    need_toolchain()
    result = make(f"BUILD_DIR={tmp_path}", "BAUD=1000000")
    out = result.stdout + result.stderr
    assert result.returncode == 0, out
    flash, flash_max, ram, ram_max = sizes(out)
    assert flash <= BUDGET * flash_max and ram <= BUDGET * ram_max, out
    assert "1000000" in (tmp_path / "flags.stamp").read_text()
