"""Build the simavr harness (``harness.c``) into a shared library, once per source version.

The library is built and cached by :mod:`sim_backend.native`. The firmware itself (the ELF the
harness runs) is built by the host, :mod:`eccbridge.firmware`: the simulator only runs one.
"""

from __future__ import annotations

import shutil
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
