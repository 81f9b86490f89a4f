"""Build the simavr harness (``harness.c``) into a shared library, once per source version.

The library is built and cached by :mod:`sim_backend.native`.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from sim_backend.native import NativeBuildError, build_library

SOURCE = Path(__file__).with_name("harness.c")
SIMAVR_INCLUDE = Path("/usr/include/simavr")
CFLAGS = ("-O2", "-std=gnu11", "-Wall", "-Wextra", "-Werror", "-fPIC", "-shared")
LIBS = ("-lsimavr", "-lm")


HarnessBuildError = NativeBuildError
"""The harness cannot be built (gcc or libsimavr-dev missing, or a compile error)."""


def missing_tools() -> list[str]:
    """What the harness build needs and is not installed (empty when it can be built)."""
    missing = []
    if shutil.which("gcc") is None:
        missing.append("gcc")
    if not (SIMAVR_INCLUDE / "sim_avr.h").is_file():
        missing.append(f"libsimavr-dev ({SIMAVR_INCLUDE}/sim_avr.h)")
    return missing


def library_path() -> Path:
    """The built harness library, building it first if needed."""
    missing = missing_tools()
    command = ["gcc", *CFLAGS, f"-I{SIMAVR_INCLUDE}", "-o", "{out}", str(SOURCE), *LIBS]
    return build_library(
        SOURCE,
        "eccbridge-avr-harness",
        command,
        "the simavr harness",
        [*missing, "(Debian: apt-get install gcc libsimavr-dev)"] if missing else (),
    )


FIRMWARE_DIR = Path(__file__).resolve().parents[2] / "firmware" / "arduino"
FIRMWARE_TOOLS = ("make", "avr-gcc", "avr-g++", "avr-objcopy", "avr-size")


def build_firmware(build_dir: Path, *, tick_pin: bool = False, baud: int | None = None) -> Path:
    """Build the Uno sketch (``make -C firmware/arduino``) into ``build_dir``; the ELF's path.

    ``tick_pin`` builds with ``ECCB_TICK_PIN=1`` (D13 high during each control tick), which is
    how the harness times the control loop.
    """
    missing = [t for t in FIRMWARE_TOOLS if shutil.which(t) is None]
    if missing:
        raise HarnessBuildError("cannot build the firmware: missing " + ", ".join(missing))
    cmd = ["make", "-C", str(FIRMWARE_DIR), "--no-print-directory", f"BUILD_DIR={build_dir}"]
    if tick_pin:
        cmd.append("ECCB_FLAGS=-DECCB_TICK_PIN=1")
    if baud is not None:
        cmd.append(f"BAUD={baud}")
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    elf = build_dir / "eccbridge.elf"
    if proc.returncode != 0 or not elf.is_file():
        raise HarnessBuildError(
            f"firmware build failed:\n{proc.stdout[-2000:]}{proc.stderr[-2000:]}"
        )
    return elf
