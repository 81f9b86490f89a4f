"""Build the simavr harness (``harness.c``) into a shared library, once per source version.

The library is built and cached by :mod:`sim_backend.native`, its key covering libsimavr's
headers and version. The include directory comes from pkg-config (``simavr.pc``) when it has
one, else Debian's ``/usr/include/simavr``. The firmware itself (the ELF the harness runs) is
built by the host, :mod:`eccbridge.firmware`: the simulator only runs one.
"""

from __future__ import annotations

import functools
import shutil
import subprocess
from pathlib import Path

from sim_backend.native import NativeBuildError, build_library, digest

SOURCE = Path(__file__).with_name("harness.c")
FALLBACK_INCLUDE = Path("/usr/include/simavr")
CFLAGS = ("-O2", "-std=gnu11", "-Wall", "-Wextra", "-Werror", "-fPIC", "-shared")
LIBS = ("-lsimavr", "-lm")


HarnessBuildError = NativeBuildError
"""The harness cannot be built (gcc or libsimavr-dev missing, or a compile error)."""


def _pkg_config(*args: str) -> str | None:
    """``pkg-config ARGS simavr``'s output, or None without pkg-config or simavr.pc."""
    if shutil.which("pkg-config") is None:
        return None
    try:
        proc = subprocess.run(
            ["pkg-config", *args, "simavr"], capture_output=True, text=True, check=False
        )
    except OSError:
        return None
    return proc.stdout.strip() if proc.returncode == 0 else None


@functools.cache
def simavr_include() -> Path:
    """libsimavr's header directory: pkg-config's, else ``/usr/include/simavr``."""
    flags = _pkg_config("--cflags-only-I")  # fails where simavr.pc's private deps are missing
    for flag in (flags or "").split():
        if flag.startswith("-I") and (Path(flag[2:]) / "sim_avr.h").is_file():
            return Path(flag[2:])
    base = _pkg_config("--variable=includedir")
    if base and (Path(base) / "simavr" / "sim_avr.h").is_file():
        return Path(base) / "simavr"
    return FALLBACK_INCLUDE


@functools.cache
def simavr_version() -> bytes:
    """What identifies the libsimavr the harness links: its version and the library's digest."""
    version = _pkg_config("--modversion") or "unknown"
    lib = "unknown"
    try:
        found = subprocess.run(
            ["gcc", "-print-file-name=libsimavr.so"], capture_output=True, text=True, check=False
        ).stdout.strip()
        if found and Path(found).is_file():
            lib = digest(Path(found).resolve())
    except OSError:
        pass
    return f"libsimavr {version} {lib}".encode()


def missing_tools() -> list[str]:
    """What the harness build needs and is not installed (empty when it can be built)."""
    missing = []
    if shutil.which("gcc") is None:
        missing.append("gcc")
    include = simavr_include()
    if not (include / "sim_avr.h").is_file():
        missing.append(f"libsimavr-dev ({include}/sim_avr.h)")
    return missing


def library_path() -> Path:
    """The built harness library, building it first if needed."""
    missing = missing_tools()
    command = ["gcc", *CFLAGS, f"-I{simavr_include()}", "-o", "{out}", str(SOURCE), *LIBS]
    return build_library(
        SOURCE,
        "eccbridge-avr-harness",
        command,
        "the simavr harness",
        [*missing, "(Debian: apt-get install gcc libsimavr-dev)"] if missing else (),
        key_extra=b"" if missing else simavr_version(),
    )
