"""``eccbridge sim`` end to end: a subprocess serving the pty, pyserial on the other end.

These run in real time, so they are kept short; the lockstep URL carries the thorough tests.
"""

from __future__ import annotations

import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import pytest
import serial

from eccbridge import protocol as p

CMD = [sys.executable, "-c", "from eccbridge.cli import main; main()", "sim"]


class Server:
    def __init__(self, proc: subprocess.Popen[str], lines: list[str]) -> None:
        self.proc = proc
        self.lines = lines

    @property
    def path(self) -> str:
        return self.lines[0]


@contextmanager
def sim(*args: str, lines: int = 1) -> Iterator[Server]:
    proc = subprocess.Popen(
        CMD + list(args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    out: queue.Queue[str] = queue.Queue()

    def pump() -> None:  # stdout is buffered: select() on its fd would miss buffered lines
        assert proc.stdout is not None
        for line in proc.stdout:
            out.put(line.strip())

    reader = threading.Thread(target=pump, daemon=True)
    reader.start()
    try:
        try:
            first = [out.get(timeout=10) for _ in range(lines)]
        except queue.Empty:
            raise AssertionError("eccbridge sim printed nothing") from None
        yield Server(proc, first)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        reader.join(timeout=10)
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()


def handshake(port: Any, timeout_s: float = 3.0) -> tuple[p.HelloReply, list[p.Frame]]:
    """HELLO, repeated every 100 ms until HELLO_REPLY (as a host does after opening)."""
    dec = p.StreamDecoder()
    frames: list[p.Frame] = []
    port.timeout = 0.1
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        port.write(b"\0" + p.encode(p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH), 7))
        t_end = time.monotonic() + 0.1
        while time.monotonic() < t_end:
            frames += dec.feed(port.read(max(1, port.in_waiting)))
            replies = [f.msg for f in frames if isinstance(f.msg, p.HelloReply)]
            if replies:
                return replies[0], frames
    raise AssertionError(f"no HELLO_REPLY; got {[f.type.name for f in frames]}")


def test_serves_a_pty_and_exits_cleanly_on_sigint() -> None:
    with sim() as srv:
        assert srv.path.startswith("/dev/")
        with serial.Serial(srv.path, 115200) as port:
            reply, _ = handshake(port)
        assert reply.board == p.Board.VIRTUAL and reply.baud == 115200
        srv.proc.send_signal(signal.SIGINT)
        assert srv.proc.wait(timeout=10) == 0
        assert srv.proc.stderr is not None
        err = srv.proc.stderr.read()
        assert "Traceback" not in err


def test_sigterm_is_a_clean_exit_too() -> None:
    with sim("--baud", "1000000") as srv:
        srv.proc.send_signal(signal.SIGTERM)
        assert srv.proc.wait(timeout=10) == 0


@pytest.mark.parametrize("args", [
    ["--speed", "fast"], ["--speed", "0"], ["--param", "nope=1"], ["--param", "mu"],
    ["--fault-dir", "sideways"], ["--tcp", "localhost:notaport"], ["--corrupt-rate", "2"],
    ["--baud", "-5"], ["--bogus"], ["--model", "round"], ["--param", "m_kg=1.5"],
    ["--model", "line", "--param", "cy_m=0.01"],
])  # fmt: skip
def test_bad_options_are_one_line_and_exit_2(args: list[str]) -> None:
    result = subprocess.run(CMD + args, capture_output=True, text=True, timeout=30, check=False)
    assert result.returncode == 2
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("eccbridge: error: ")


def test_tcp_server_on_localhost() -> None:
    with sim("--tcp", "0", lines=2) as srv:
        url = srv.lines[1]
        assert url.startswith("socket://127.0.0.1:")
        port = serial.serial_for_url(url, timeout=0.1)
        try:
            reply, _ = handshake(port)
            assert reply.board == p.Board.VIRTUAL
        finally:
            port.close()


def test_reset_on_open_keeps_the_board_silent_for_the_delay() -> None:
    with sim("--reset-delay", "0.4") as srv:
        time.sleep(0.2)
        with serial.Serial(srv.path, 115200) as port:
            t0 = time.monotonic()
            _reply, frames = handshake(port)
            elapsed = time.monotonic() - t0
            assert 0.35 < elapsed < 1.5
            assert isinstance(frames[0].msg, p.Event) and frames[0].msg.event == p.EventCode.BOOT


def test_speed_factor_runs_device_time_faster() -> None:
    with sim("--speed", "5", "--baud", "1000000") as srv, serial.Serial(srv.path) as port:
        handshake(port)
        dec = p.StreamDecoder()
        port.write(p.encode(p.SetTelemetry(100, 0), 8))
        t0 = time.monotonic()
        frames: list[p.Frame] = []
        got: list[p.Telemetry] = []
        while len(got) < 80:  # 0.8 s of device time, in silence
            frames += dec.feed(port.read(max(1, port.in_waiting)))
            got = [f.msg for f in frames if isinstance(f.msg, p.Telemetry)]
        wall = time.monotonic() - t0
        device = (got[79].t_us - got[0].t_us) / 1e6
        assert device == pytest.approx(0.79)
        assert device / wall > 2.5  # about 5 times faster than the wall clock
        # The 500 ms watchdog tripped in device time: after 0.1 s of wall time.
        trips = [
            f.msg
            for f in frames
            if isinstance(f.msg, p.Event) and f.msg.event == p.EventCode.HOST_TIMEOUT
        ]
        assert len(trips) == 1
        assert any(t.flags & p.TelemetryFlag.HOST_TIMEOUT for t in got)


def test_disconnect_fault_closes_the_pty() -> None:
    with sim("--disconnect-after", "0.5") as srv:
        port = serial.Serial(srv.path, 115200, timeout=0.1)
        try:
            handshake(port)
            with pytest.raises(serial.SerialException):
                deadline = time.monotonic() + 5.0
                while time.monotonic() < deadline:
                    port.read(100)
                    port.write(p.encode(p.Heartbeat(), 9))
        finally:
            port.close()
        assert srv.proc.wait(timeout=10) == 0
        assert srv.proc.stderr is not None
        assert "disconnected" in srv.proc.stderr.read()


def test_corrupting_line_is_survived_over_the_pty() -> None:
    with sim("--corrupt-rate", "0.01", "--baud", "1000000", "--seed", "4") as srv, \
            serial.Serial(srv.path) as port:  # fmt: skip
        handshake(port)
        dec = p.StreamDecoder()
        port.write(p.encode(p.SetTelemetry(500, 1), 10))
        frames: list[p.Frame] = []
        t_end = time.monotonic() + 0.8
        while time.monotonic() < t_end:
            port.timeout = 0.05
            frames += dec.feed(port.read(max(1, port.in_waiting)))
            port.write(p.encode(p.Heartbeat(), 11))
        assert dec.stats.dropped > 0 and len(frames) > 50
        # What was accepted is well formed and in order: telemetry numbers only grow.
        seqs = [f.msg.tel_seq for f in frames if isinstance(f.msg, p.Telemetry)]
        assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
