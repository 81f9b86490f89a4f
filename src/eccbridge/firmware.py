"""Building and flashing the Arduino firmware from wherever eccbridge is installed.

Two toolchains, chosen in this order:

* **offline**: the sketch's own ``Makefile`` with Debian's Arduino core and avr-gcc (what CI and
  the simulator use; no network), uploading with avrdude;
* **arduino-cli** with the ``arduino:avr`` core installed, for machines set up the Arduino way.

The sources come from :func:`eccbridge.resources.firmware_dir` (the checkout, or the copy inside
the wheel), and builds go to a cache folder per board, baud and options, so a second ``build`` is
quick and a wheel's installation is never written to.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from eccbridge import resources
from eccbridge.errors import EccbridgeError, UsageError

BOARDS = {"uno": "arduino:avr:uno", "mega": "arduino:avr:mega:cpu=atmega2560"}
"""Board name -> arduino-cli's fully qualified board name."""
MCUS = {"uno": "atmega328p", "mega": "atmega2560"}
AVRDUDE_PROGRAMMERS = {"uno": "arduino", "mega": "wiring"}
OFFLINE_TOOLS = ("make", "avr-gcc", "avr-g++", "avr-objcopy", "avr-size")
ARDUINO_CORE = Path("/usr/share/arduino/hardware/arduino/avr/cores/arduino/Arduino.h")


class FirmwareBuildError(EccbridgeError):
    """The firmware could not be built or flashed (a tool missing, a compile or upload error)."""

    exit_code = 3


@dataclass(frozen=True)
class Built:
    """A firmware build: its ELF and HEX, the toolchain that made it, and the size report."""

    elf: Path
    hex: Path
    toolchain: str
    report: str


def cache_root() -> Path:
    """Where builds go (``$ECCBRIDGE_CACHE_DIR/firmware``, default ``~/.cache/eccbridge``)."""
    base = os.environ.get("ECCBRIDGE_CACHE_DIR") or Path.home() / ".cache" / "eccbridge"
    return Path(base) / "firmware"


def check_board(board: str) -> str:
    """``board`` lower-cased, or a :class:`UsageError` naming the supported boards."""
    name = board.lower()
    if name not in BOARDS:
        raise UsageError(f"board must be one of {', '.join(BOARDS)}, got {board!r}")
    return name


def offline_missing() -> list[str]:
    """What the offline build lacks on this machine (empty when it can run)."""
    missing = [t for t in OFFLINE_TOOLS if shutil.which(t) is None]
    if not ARDUINO_CORE.is_file():
        missing.append(f"the Arduino core ({ARDUINO_CORE.parent})")
    return missing


def _sources_digest(folder: Path) -> str:
    """A digest of the sketch's sources, so a changed source never reuses an old build."""
    digest = hashlib.sha256()
    for path in sorted((folder / "eccbridge").iterdir()):
        if path.suffix in (".ino", ".cpp", ".h"):
            digest.update(path.name.encode() + b"\0" + path.read_bytes())
    digest.update((folder / "Makefile").read_bytes())
    return digest.hexdigest()[:12]


def build_dir_for(board: str, baud: int | None, flags: Sequence[str]) -> Path:
    """The cache folder of one build configuration of the current sources."""
    key = hashlib.sha256(repr((board, baud, tuple(flags))).encode()).hexdigest()[:8]
    return cache_root() / f"{board}-{_sources_digest(resources.firmware_dir())}-{key}"


def build(
    board: str = "uno",
    *,
    baud: int | None = None,
    flags: Sequence[str] = (),
    build_dir: Path | None = None,
    toolchain: str = "auto",
) -> Built:
    """Build the sketch for ``board``; ``flags`` are ``-D`` options of ``config.h``.

    ``toolchain`` is ``offline``, ``arduino-cli`` or ``auto`` (offline when its tools are
    installed, else arduino-cli, else a :class:`FirmwareBuildError` saying what to install).
    """
    board = check_board(board)
    folder = resources.firmware_dir()
    out = build_dir or build_dir_for(board, baud, flags)
    chosen = _choose_toolchain(toolchain)
    if chosen == "offline":
        cmd = [
            "make",
            "-C",
            str(folder),
            "--no-print-directory",
            f"BOARD={board}",
            f"BUILD_DIR={out}",
            f"SKETCH_DIR={folder / 'eccbridge'}",
        ]
        if baud is not None:
            cmd.append(f"BAUD={baud}")
        if flags:
            cmd.append("ECCB_FLAGS=" + " ".join(flags))
    else:
        props = [f"-D{f.removeprefix('-D')}" for f in flags]
        if baud is not None:
            props.append(f"-DECCB_BAUD={baud}UL")
        cmd = ["arduino-cli", "compile", "--fqbn", BOARDS[board], "--output-dir", str(out)]
        if props:
            cmd += ["--build-property", "compiler.cpp.extra_flags=" + " ".join(props)]
        cmd.append(str(folder / "eccbridge"))
    proc = _run(cmd, f"{chosen} build")
    elf, hex_ = out / "eccbridge.elf", out / "eccbridge.hex"
    if chosen == "arduino-cli":
        elf, hex_ = out / "eccbridge.ino.elf", out / "eccbridge.ino.hex"
    if not elf.is_file():
        raise FirmwareBuildError(f"{chosen} build made no ELF in {out}")
    report = (
        "\n".join(line for line in proc.stdout.splitlines() if "eccbridge" in line) or proc.stdout
    )
    return Built(elf, hex_, chosen, report.strip())


def upload(built: Built, board: str, port: str, *, dry_run: bool = False) -> list[str]:
    """Flash ``built`` onto the board at ``port``; the command that was (or would be) run."""
    board = check_board(board)
    if built.toolchain == "arduino-cli":
        cmd = [
            "arduino-cli",
            "upload",
            "-p",
            port,
            "--fqbn",
            BOARDS[board],
            "--input-file",
            str(built.hex),
        ]
    else:
        if shutil.which("avrdude") is None and not dry_run:
            raise FirmwareBuildError(
                "cannot upload: avrdude not found (Debian: apt-get install avrdude)"
            )
        cmd = [
            "avrdude",
            "-p",
            MCUS[board],
            "-c",
            AVRDUDE_PROGRAMMERS[board],
            "-P",
            port,
            "-b",
            "115200",
            "-D",
            "-U",
            f"flash:w:{built.hex}:i",
        ]
    if not dry_run:
        _run(cmd, "upload")
    return cmd


def _choose_toolchain(toolchain: str) -> str:
    if toolchain not in ("auto", "offline", "arduino-cli"):
        raise UsageError(f"toolchain must be auto, offline or arduino-cli, got {toolchain!r}")
    missing = offline_missing()
    if toolchain == "offline" or (toolchain == "auto" and not missing):
        if missing:
            raise FirmwareBuildError(_install_hint("offline build", missing))
        return "offline"
    if shutil.which("arduino-cli") is not None:
        return "arduino-cli"
    if toolchain == "arduino-cli":
        raise FirmwareBuildError(
            "arduino-cli not found on PATH (https://arduino.github.io/arduino-cli/)"
        )
    raise FirmwareBuildError(_install_hint("firmware build", missing) + ", or install arduino-cli")


def _install_hint(what: str, missing: list[str]) -> str:
    return (
        f"cannot run the {what}: missing {', '.join(missing)} (Debian: apt-get install make "
        "gcc-avr avr-libc arduino-core-avr)"
    )


def _run(cmd: list[str], what: str) -> subprocess.CompletedProcess[str]:
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    except OSError as exc:
        raise FirmwareBuildError(f"{what}: cannot run {cmd[0]}: {exc.strerror}") from None
    if proc.returncode != 0:
        tail = (proc.stderr.strip() or proc.stdout.strip()).splitlines()[-3:]
        raise FirmwareBuildError(
            f"{what} failed ({cmd[0]} exit {proc.returncode}): " + " | ".join(tail)
        )
    return proc
