"""Build the simavr harness (``harness.c``) into a shared library, once per source version.

The library goes to ``$ECCBRIDGE_CACHE_DIR`` (default ``$XDG_CACHE_HOME/eccbridge``, else
``~/.cache/eccbridge``) under a name holding a hash of the source and the flags, written to a
temporary name and renamed, so that parallel builds and parallel instances never clash.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from eccbridge.errors import UsageError

SOURCE = Path(__file__).with_name("harness.c")
SIMAVR_INCLUDE = Path("/usr/include/simavr")
CFLAGS = ("-O2", "-std=gnu11", "-Wall", "-Wextra", "-Werror", "-fPIC", "-shared")
LIBS = ("-lsimavr", "-lm")


class HarnessBuildError(UsageError):
    """The harness cannot be built (gcc or libsimavr-dev missing, or a compile error)."""


def cache_dir() -> Path:
    """Where built harnesses are kept."""
    env = os.environ.get("ECCBRIDGE_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "eccbridge"


def missing_tools() -> list[str]:
    """What the harness build needs and is not installed (empty when it can be built)."""
    missing = []
    if shutil.which("gcc") is None:
        missing.append("gcc")
    if not (SIMAVR_INCLUDE / "sim_avr.h").is_file():
        missing.append(f"libsimavr-dev ({SIMAVR_INCLUDE}/sim_avr.h)")
    return missing


def _command(out: Path) -> list[str]:
    return ["gcc", *CFLAGS, f"-I{SIMAVR_INCLUDE}", "-o", str(out), str(SOURCE), *LIBS]


def library_path() -> Path:
    """The built harness library, building it first if needed."""
    digest = hashlib.sha256(SOURCE.read_bytes() + " ".join(_command(Path())).encode()).hexdigest()
    target = cache_dir() / f"eccbridge-avr-harness-{digest[:16]}.so"
    if target.is_file():
        return target
    missing = missing_tools()
    if missing:
        raise HarnessBuildError(
            "cannot build the simavr harness: missing " + ", ".join(missing)
            + " (Debian: apt-get install gcc libsimavr-dev)"
        )  # fmt: skip
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=".harness-", suffix=".so", dir=target.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        proc = subprocess.run(_command(tmp), capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise HarnessBuildError(f"cannot build the simavr harness:\n{proc.stderr.strip()}")
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)
    return target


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
