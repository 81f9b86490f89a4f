"""End to end through a real pseudo-terminal: ``eccbridge sim`` and ``eccbridge run`` as processes.

The device is the simulated rig served in real time; the host is the installed command line, so
these runs exercise the same path as a user with a board on /dev/ttyACM0.
"""

from __future__ import annotations

import csv
import math
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

import pytest
import serial

from eccbridge import protocol as p

if sys.platform == "win32":  # pragma: no cover
    pytest.skip("pseudo-terminals are POSIX", allow_module_level=True)

CLI = [sys.executable, "-c", "from eccbridge.cli import main; main()"]


@contextmanager
def sim_server(*args: str) -> Iterator[str]:
    """``eccbridge sim ARGS`` in a subprocess; yields its pty path; terminates it at the end."""
    proc = subprocess.Popen(
        [*CLI, "sim", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout is not None
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/"), proc.stderr.read() if proc.stderr else path
        yield path
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()


def run_cli(*args: str, timeout: float = 30) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout)


def read_rows(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def check_rows_sane(rows: list[dict[str, str]]) -> None:
    """Every value as the device could send it: no corrupt number reached the CSV."""
    seqs = [int(r["seq"]) for r in rows]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    times = [float(r["t_s"]) for r in rows]
    assert times == sorted(times)
    for r in rows:
        assert -1.0 <= float(r["duty0"]) <= 1.0 and -1.0 <= float(r["duty1"]) <= 1.0
        assert abs(float(r["w0_rad_s"])) < 100 and abs(float(r["w1_rad_s"])) < 100
        assert int(r["mode0"]) in (0, 1, 2, 3) and int(r["flags"]) < 256
        x = float(r["x_m"])
        assert math.isnan(x) or abs(x) < 10


def test_run_through_the_pty(tmp_path: Path) -> None:
    out = tmp_path / "forth.csv"
    with sim_server() as pty:
        res = run_cli("run", "--port", pty, "--profile", "w0=duty:-1@1s", "--csv", str(out))
    assert res.returncode == 0, res.stderr
    assert "displacement: x +" in res.stdout and "telemetry lost 0" in res.stdout
    rows = read_rows(out)
    assert len(rows) > 50
    check_rows_sane(rows)


def test_unplugged_mid_run_keeps_rows_and_fails_clearly(tmp_path: Path) -> None:
    out = tmp_path / "unplug.csv"
    # counted from the server's start: leaves the host ~1.5 s to start and ~1 s to run
    with sim_server("--disconnect-after", "3") as pty:
        res = run_cli("run", "--port", pty, "--profile", "w0=duty:0.8@10s", "--csv", str(out))
    assert res.returncode == 3, res.stderr
    lines = res.stderr.strip().splitlines()
    assert lines[-1].startswith("eccbridge: error: lost ") and "Traceback" not in res.stderr
    rows = read_rows(out)
    check_rows_sane(rows)
    # rows up to the moment of the disconnection are there (100 Hz asked)
    assert len(rows) > 20
    assert float(rows[-1]["t_s"]) > 0.2


def test_silent_host_lets_the_device_watchdog_stop_the_wheels(tmp_path: Path) -> None:
    out = tmp_path / "killed.csv"
    with sim_server() as pty:
        host = subprocess.Popen(
            [*CLI, "run", "--port", pty, "--profile", "w0=duty:0.8@30s", "--csv", str(out)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        # wait (on the CSV, bounded) until the wheel runs, then kill the host hard
        deadline_rows = 0
        while deadline_rows < 200 and host.poll() is None:
            try:
                rows = read_rows(out)
            except FileNotFoundError:
                rows = []
            if any(abs(float(r["duty0"]) - 0.8) < 1e-3 for r in rows):
                break
            deadline_rows += 1
            with suppress(subprocess.TimeoutExpired):
                host.wait(timeout=0.05)
        os.kill(host.pid, signal.SIGKILL)
        host.wait()
        # listen without sending a byte (that would feed the watchdog): the device must stop
        # the wheel by itself, announce it, and keep it stopped
        port = serial.Serial(pty, 115200, timeout=0.1)
        decoder = p.StreamDecoder()
        frames: list[p.Frame] = []
        try:
            for _ in range(100):  # at most 10 s
                frames += decoder.feed(port.read(4096))
                kinds = [f.msg for f in frames]
                timeouts = [
                    i
                    for i, m in enumerate(kinds)
                    if isinstance(m, p.Event) and m.event == p.EventCode.HOST_TIMEOUT
                ]
                if timeouts and any(isinstance(m, p.Telemetry) for m in kinds[timeouts[0] :]):
                    break
        finally:
            port.close()
        assert timeouts, "no EVENT(HOST_TIMEOUT) from the device"
        after = [m for m in kinds[timeouts[0] :] if isinstance(m, p.Telemetry)]
        assert after and all(t.duty0_q15 == 0 for t in after)
        assert all(t.flags & p.TelemetryFlag.HOST_TIMEOUT for t in after)
        before = [m for m in kinds[: timeouts[0]] if isinstance(m, p.Telemetry)]
        assert not before or before[0].duty0_q15 != 0  # it was still running when we listened
    assert any(abs(float(r["duty0"]) - 0.8) < 1e-3 for r in read_rows(out))


def test_corrupted_line_completes_and_counts_losses(tmp_path: Path) -> None:
    out = tmp_path / "noisy.csv"
    with sim_server("--corrupt-rate", "0.0005", "--seed", "7") as pty:
        res = run_cli("run", "--port", pty, "--profile", "w0=duty:0.7@2s", "--csv", str(out))
    assert res.returncode == 0, res.stderr
    summary = res.stdout
    lost = int(summary.split("telemetry lost ")[1].split()[0])
    dropped = int(summary.split("errors: ")[1].split()[0])
    assert lost > 0 and dropped > 0
    rows = read_rows(out)
    check_rows_sane(rows)
    recorded = int(summary.split("telemetry ")[1].split(" recorded")[0])
    assert len(rows) == recorded  # the summary counts what the CSV holds
