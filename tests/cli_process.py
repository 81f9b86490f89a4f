"""Running the installed ``eccbridge`` in a process of its own, for what needs one: Ctrl-C, and a
viewer that already runs (a headless Rerun gRPC proxy)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

ECCBRIDGE = str(Path(sys.executable).with_name("eccbridge"))
RERUN = str(Path(sys.executable).with_name("rerun"))


def interrupt_a_run(
    args: list[str],
    csv_path: Path,
    rows: int = 30,
    env: Mapping[str, str] | None = None,
    signum: int = signal.SIGINT,
) -> tuple[int, str]:
    """Start ``eccbridge run ARGS --csv CSV_PATH``, send it ``signum`` (Ctrl-C) once ``rows``
    rows are written; its exit code and standard error."""
    proc = subprocess.Popen(
        [ECCBRIDGE, "run", *args, "--csv", str(csv_path)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=dict(env) if env is not None else None,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 30  # a guard against a hang, not an assertion on speed
        while time.monotonic() < deadline and proc.poll() is None:
            if csv_path.exists() and csv_path.read_text().count("\n") > rows:
                break
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, err


def free_port() -> int:
    """A TCP port nothing listens on (now)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def listening(port: int) -> bool:
    """Whether something accepts connections on 127.0.0.1:``port``."""
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.2):
            return True
    except OSError:
        return False


@contextmanager
def running_viewer(port: int, save: Path | None = None) -> Iterator[None]:
    """A viewer that already runs on ``port``: ``rerun --serve-grpc`` (saving to ``save``)."""
    extra = ["--save", str(save)] if save is not None else []
    server = subprocess.Popen(
        [RERUN, "--serve-grpc", "--port", str(port), "--server-memory-limit", "100MB", *extra],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 30  # a guard against a hang, not an assertion on speed
        while not listening(port) and time.monotonic() < deadline:
            time.sleep(0.05)
        yield
    finally:
        # `rerun` is a Python wrapper around the binary: end the session it leads, both of them.
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(10)
