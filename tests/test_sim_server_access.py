"""``eccbridge sim`` against hostile and competing clients: one controller, observers, a token,
exclusive ports, a client that resets its connection, and speeds no device can keep.

The servers run in-process in a thread where the test needs to look inside, and as the CLI in a
subprocess where signals and output matter.
"""

from __future__ import annotations

import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import pytest
import serial

import sim_backend.transports  # noqa: F401  (registers sim:// and simtcp://)
from eccbridge import protocol as p
from eccbridge.rig import Rig
from eccbridge.rig.errors import RigConnectionError
from sim_backend.device.body import LineModel
from sim_backend.device.core import VirtualDevice
from sim_backend.device.native_device import NativeDevice
from sim_backend.transports.options import SimOptions
from sim_backend.transports.server import SimServer
from sim_backend.transports.tcp_access import MAGIC, preamble

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals are POSIX")
CMD = [sys.executable, "-c", "from eccbridge.cli import main; main()", "sim"]
HELLO = b"\0" + p.encode(p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH), 1)


@contextmanager
def serving(tcp: tuple[str, int] | None = ("127.0.0.1", 0), **kwargs: Any) -> Iterator[SimServer]:
    notices: list[str] = []
    server = SimServer(
        SimOptions(LineModel(), baud=1_000_000), tcp=tcp, on_notice=notices.append, **kwargs
    )
    server.notices = notices  # type: ignore[attr-defined]
    errors: list[BaseException] = []

    def run() -> None:
        try:
            server.serve()
        except BaseException as exc:  # the test asserts there was none
            errors.append(exc)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    try:
        yield server
        assert thread.is_alive(), f"the server died: {errors!r}"
    finally:
        server.stop()
        thread.join(timeout=10)
        server.close()
    assert not errors, errors


def _address(server: SimServer) -> tuple[str, int]:
    address = server.tcp_address
    assert address is not None
    return "127.0.0.1", address[1]


def _hello_reply(sock: socket.socket, timeout_s: float = 3.0) -> p.HelloReply | None:
    """Send HELLO until HELLO_REPLY comes back (None if the connection is refused or closed)."""
    dec = p.StreamDecoder()
    sock.settimeout(0.1)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        sock.sendall(HELLO)
        try:
            data = sock.recv(4096)
        except TimeoutError:
            continue
        if not data:
            return None
        for f in dec.feed(data):
            if isinstance(f.msg, p.HelloReply):
                return f.msg
    return None


def _refusal(sock: socket.socket, timeout_s: float = 3.0) -> bytes:
    """What a refused client reads before the server closes its connection."""
    sock.settimeout(timeout_s)
    data = b""
    while True:
        try:
            chunk = sock.recv(4096)
        except (TimeoutError, ConnectionResetError):
            break
        if not chunk:
            break
        data += chunk
    return data


def test_a_client_resetting_its_connection_cannot_crash_the_server() -> None:
    """HELLO, SET_TELEMETRY(200, ground truth), no reading, then a reset (SO_LINGER 0)."""
    with serving() as server:
        address = _address(server)
        for k in range(40):
            sock = socket.create_connection(address)
            sock.sendall(HELLO + p.encode(p.SetTelemetry(200, 1), 2))
            time.sleep(0.002 * (k % 7))
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            sock.close()
        time.sleep(0.2)
        with socket.create_connection(address) as sock:
            assert _hello_reply(sock) is not None


def test_one_controlling_client_at_a_time_the_second_is_told_why() -> None:
    with serving() as server:
        address = _address(server)
        with socket.create_connection(address) as first:
            assert _hello_reply(first) is not None
            with socket.create_connection(address) as second:
                second.sendall(HELLO)
                answer = _refusal(second)
            assert answer.startswith(MAGIC + b"ERROR busy")
            assert _hello_reply(first) is not None  # the first one still has the rig
        # Once the first has gone, the next one gets it.
        with socket.create_connection(address) as third:
            assert _hello_reply(third) is not None


def test_stop_from_a_second_client_cannot_stop_the_first_ones_run() -> None:
    with serving() as server:
        url = f"socket://127.0.0.1:{_address(server)[1]}"
        with Rig.open(url, connect_timeout_s=3.0) as rig:
            rig.set_speed(10.0)
            with pytest.raises(RigConnectionError):  # noqa: SIM117  (the inner open must fail)
                with Rig.open(url, connect_timeout_s=1.0) as other:
                    other.stop()
            rig.sleep(0.2)
            rig.command(p.Heartbeat())
            device = server.link.device
            assert isinstance(device, VirtualDevice | NativeDevice)
            assert device.wheel_mode(0) == p.WheelMode.SPEED  # still under speed control


def test_an_observer_sees_the_output_and_cannot_drive_the_rig() -> None:
    with serving() as server:
        host, port = _address(server)
        with socket.create_connection((host, port)) as ctl:
            assert _hello_reply(ctl) is not None
            ctl.sendall(p.encode(p.SetWatchdog(10000), 2) + p.encode(p.SetTelemetry(100, 0), 3))
            watcher = serial.serial_for_url(f"simtcp://{host}:{port}?mode=observe", timeout=0.5)
            try:
                watcher.write(p.encode(p.Stop(), 9))  # reaches nobody
                frames: list[p.Frame] = []
                dec = p.StreamDecoder()
                deadline = time.monotonic() + 2.0
                while len(frames) < 10 and time.monotonic() < deadline:
                    frames += [
                        f for f in dec.feed(watcher.read(500)) if isinstance(f.msg, p.Telemetry)
                    ]
                    ctl.recv(65536)
                assert len(frames) >= 10
                assert not any(isinstance(f.msg, p.Ack) and f.msg.cmd_seq == 9 for f in frames)
            finally:
                watcher.close()


def test_beyond_loopback_a_token_is_required_and_given_in_the_url() -> None:
    with serving(tcp=("0.0.0.0", 0)) as server:
        url = server.tcp_url
        assert url is not None and url.startswith("simtcp://0.0.0.0:") and "token=" in url
        port = _address(server)[1]
        with socket.create_connection(("127.0.0.1", port)) as plain:
            plain.sendall(HELLO)
            assert _refusal(plain).startswith(MAGIC + b"ERROR this simulator needs a token")
        with socket.create_connection(("127.0.0.1", port)) as wrong:
            wrong.sendall(preamble("not-the-token", "control"))
            assert _refusal(wrong).startswith(MAGIC + b"ERROR wrong or missing token")
        with pytest.raises(serial.SerialException, match="wrong or missing token"):
            serial.serial_for_url(f"simtcp://127.0.0.1:{port}?token=nope")
        good = url.replace("0.0.0.0", "127.0.0.1")
        with Rig.open(good, connect_timeout_s=3.0) as rig:
            assert rig.info is not None and rig.info.board_name == "virtual"


def test_a_second_rig_on_the_same_pty_is_refused() -> None:
    with serving(tcp=None) as server, Rig.open(server.path, 1_000_000, reset_wait_s=0) as rig:
        with pytest.raises(RigConnectionError, match="another program has it open"):
            Rig.open(server.path, 1_000_000, reset_wait_s=0, connect_timeout_s=1.0)
        rig.command(p.Heartbeat())


def test_the_pty_server_notices_a_second_program_opening_it() -> None:
    holder = (
        "import serial, sys, time; s = serial.Serial(sys.argv[1], 115200); "
        "print('open', flush=True); time.sleep(3)"
    )
    with serving(tcp=None) as server:
        procs = [
            subprocess.Popen(
                [sys.executable, "-c", holder, server.path], stdout=subprocess.PIPE, text=True
            )
            for _ in range(2)
        ]
        try:
            for proc in procs:
                assert proc.stdout is not None and proc.stdout.readline().strip() == "open"
            deadline = time.monotonic() + 3.0
            while not server.second_openers and time.monotonic() < deadline:
                time.sleep(0.05)
        finally:
            for proc in procs:
                proc.kill()
                proc.wait()
        assert server.second_openers >= 1
        assert any("open in more than one program" in n for n in server.notices)  # type: ignore[attr-defined]


def test_eccbridge_sim_refuses_a_speed_beyond_its_bound_in_one_line() -> None:
    result = subprocess.run(
        [*CMD, "--speed", "1e300"], capture_output=True, text=True, timeout=30, check=False
    )
    assert result.returncode == 2 and result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "speed must be a positive number up to 1000" in lines[0]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_eccbridge_sim_at_its_top_speed_answers_and_stops_on_a_signal(sig: int) -> None:
    proc = subprocess.Popen(
        [*CMD, "--speed", "1000", "--baud", "1000000"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/")
        with serial.Serial(path, 1_000_000, timeout=0.1) as port:
            dec = p.StreamDecoder()
            replies: list[p.Frame] = []
            deadline = time.monotonic() + 5.0
            while not replies and time.monotonic() < deadline:
                port.write(HELLO)
                replies = [f for f in dec.feed(port.read(4096)) if isinstance(f.msg, p.HelloReply)]
            assert replies, "no HELLO_REPLY at --speed 1000"
        proc.send_signal(sig)
        assert proc.wait(timeout=5) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()
