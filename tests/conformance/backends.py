"""The devices the conformance suite can run against, each behind a pyserial-like port.

A backend is a context manager (``start``) that yields a :class:`Backend`: something that opens a
fresh port to the device and says how time passes there. To add one (the firmware in simavr, a
real board), write a function like :func:`sim_pty` and add it to :data:`BACKENDS`; the whole
suite then runs against it. ``sim-lockstep`` is the virtual device (the sketch's C++ built
natively where g++ is, else the Python port of the firmware), ``sim-python`` the Python port
always, ``firmware`` the real sketch in simavr (docs/firmware-in-the-loop.md).
``ECCBRIDGE_CONFORMANCE_BACKENDS`` (comma-separated names) picks which run;
``ECCBRIDGE_CONFORMANCE_PORT=/dev/ttyACM0`` adds a real board on that port.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import serial

SIM_PTY_ARGS = ("--baud", "1000000")


@dataclass
class Backend:
    """A device under test.

    ``open()`` returns a new open port; ``clock(port)`` the backend's time in seconds (the wall
    clock, or device time for lockstep); ``shared`` says whether ports share one device (then each
    test first normalises its state); ``virtual`` whether it is a simulated device (which has
    GROUND_TRUTH and board id 3).
    """

    name: str
    open: Callable[[], Any]
    clock: Callable[[Any], float]
    shared: bool
    virtual: bool


def _wall(_port: Any) -> float:
    return time.monotonic()


@contextlib.contextmanager
def sim_lockstep() -> Iterator[Backend]:
    """The in-process ``sim://`` URL in lockstep: a fresh device per port, device time."""
    import sim_backend.transports  # noqa: F401  (registers sim://)

    def open_port() -> Any:
        return serial.serial_for_url("sim://?lockstep=1", timeout=0.1)

    yield Backend("sim-lockstep", open_port, lambda port: port.link.now_s, False, True)


@contextlib.contextmanager
def sim_python() -> Iterator[Backend]:
    """``sim-lockstep`` with the Python port of the firmware (``ECCBRIDGE_DEVICE_NATIVE=0``), the
    reference the native device (the sketch's C++, ``sim-lockstep``'s) is checked against."""
    import sim_backend.transports  # noqa: F401  (registers sim://)

    def open_port() -> Any:
        before = os.environ.get("ECCBRIDGE_DEVICE_NATIVE")
        os.environ["ECCBRIDGE_DEVICE_NATIVE"] = "0"
        try:
            return serial.serial_for_url("sim://?lockstep=1", timeout=0.1)
        finally:
            if before is None:
                del os.environ["ECCBRIDGE_DEVICE_NATIVE"]
            else:
                os.environ["ECCBRIDGE_DEVICE_NATIVE"] = before

    yield Backend("sim-python", open_port, lambda port: port.link.now_s, False, True)


@contextlib.contextmanager
def sim_pty() -> Iterator[Backend]:
    """``eccbridge sim`` in a subprocess, real time, reached through its pseudo-terminal."""
    cmd = [sys.executable, "-c", "from eccbridge.cli import main; main()", "sim", *SIM_PTY_ARGS]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        path = proc.stdout.readline().strip()
        if not path.startswith("/dev/"):
            _out, err = proc.communicate(timeout=5)
            raise RuntimeError(f"eccbridge sim did not print a device path: {path!r} {err!r}")

        def open_port() -> Any:
            return serial.Serial(path, 1_000_000, timeout=0.1)

        yield Backend("sim-pty", open_port, _wall, True, True)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()


@contextlib.contextmanager
def hardware_port() -> Iterator[Backend]:
    """A real board (or anything else) on ``ECCBRIDGE_CONFORMANCE_PORT``; waits out its reset."""
    path = os.environ["ECCBRIDGE_CONFORMANCE_PORT"]
    baud = int(os.environ.get("ECCBRIDGE_CONFORMANCE_BAUD", "115200"))

    def open_port() -> Any:
        port = serial.Serial(path, baud, timeout=0.1)
        time.sleep(float(os.environ.get("ECCBRIDGE_CONFORMANCE_RESET_S", "2.0")))
        return port

    yield Backend("port", open_port, _wall, True, False)


_FIRMWARE_ELF: dict[str, str] = {}


def firmware_elf() -> str:
    """The Uno firmware ELF for the ``firmware`` backend, built once per process.

    ``ECCBRIDGE_FIRMWARE_ELF`` names a prebuilt one; otherwise :func:`eccbridge.firmware.build`
    builds it into its cache (keyed by the sources, so never stale). Missing tools (avr-gcc, gcc,
    libsimavr-dev) skip the tests with the reason, or fail them with
    ``ECCBRIDGE_REQUIRE_FIRMWARE_TOOLS=1`` (CI).
    """
    if "elf" not in _FIRMWARE_ELF:
        from pathlib import Path

        import pytest

        from eccbridge import firmware as firmware_tools
        from sim_backend.avr import build

        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
        from toolcheck import REQUIRE_ENV, tools_required

        missing = build.missing_tools() + firmware_tools.offline_missing()
        if missing:
            reason = "firmware in simavr: missing " + ", ".join(missing)
            if tools_required():
                pytest.fail(f"{reason} and {REQUIRE_ENV}=1", pytrace=False)
            print(f"skipping: {reason}", file=sys.stderr)
            pytest.skip(reason)
        env = os.environ.get("ECCBRIDGE_FIRMWARE_ELF")
        if env:
            _FIRMWARE_ELF["elf"] = env
        else:
            # The cached build of the current sources (keyed by their digest), as the CLI's.
            _FIRMWARE_ELF["elf"] = str(firmware_tools.build("uno", toolchain="offline").elf)
        build.library_path()
    return _FIRMWARE_ELF["elf"]


@contextlib.contextmanager
def firmware() -> Iterator[Backend]:
    """The real firmware (Uno ELF) in simavr behind ``sim://?firmware=...&lockstep=1``."""
    import sim_backend.transports  # noqa: F401  (registers sim://)

    url = f"sim://?firmware={firmware_elf()}&lockstep=1"

    def open_port() -> Any:
        return serial.serial_for_url(url, timeout=0.1)

    yield Backend("firmware", open_port, lambda port: port.link.now_s, False, False)


BACKENDS: dict[str, Callable[[], contextlib.AbstractContextManager[Backend]]] = {
    "sim-lockstep": sim_lockstep,
    "sim-python": sim_python,
    "sim-pty": sim_pty,
    "port": hardware_port,
    "firmware": firmware,
}


def selected() -> list[str]:
    """Backend names to run: the environment's choice, else the simulated ones and the firmware in
    simavr (and a port)."""
    env = os.environ.get("ECCBRIDGE_CONFORMANCE_BACKENDS")
    if env:
        names = [n.strip() for n in env.split(",") if n.strip()]
        unknown = [n for n in names if n not in BACKENDS]
        if unknown:
            raise ValueError(f"unknown conformance backends {unknown}; known: {list(BACKENDS)}")
        return names
    names = ["sim-lockstep", "sim-python", "sim-pty", "firmware"]
    if os.environ.get("ECCBRIDGE_CONFORMANCE_PORT"):
        names.append("port")
    return names
