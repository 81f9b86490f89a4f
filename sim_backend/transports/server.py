"""The virtual device served in real time on a pseudo-terminal, and optionally on TCP.

``eccbridge sim`` runs a :class:`SimServer`: any serial program (pyserial, picocom, the eccbridge
CLI) opens the pty's slave path like a real port; a remote host may connect over TCP instead.
Both see the same device; bytes from either reach it, and what it sends goes to both.

One thread, no busy loop: ``select`` sleeps until a host byte arrives, an answer in flight to the
host has arrived, or the next batch of control ticks is due (every ``period_s`` of wall time,
2 ms by default), whichever is first. Link time is the wall clock times ``speed``; a device that
cannot keep up lets its time slip, says so through ``on_notice`` (stderr in ``eccbridge sim``)
and stays answerable (:class:`~sim_backend.transports.link.RealTimeDriver`).

The master side runs in packet mode (``TIOCPKT``), in which the kernel reports when the slave's
input is flushed, as pyserial does when it opens a port. Then the server looks for a second
program holding the slave (which would take over the rig: eccbridge opens ports exclusively, but
other programs may not) and says so; with ``reset_delay_s`` > 0 the device also reboots and
stays silent ``reset_delay_s``, as an Uno does when the port opens.

TCP has one *controlling* client at a time (:mod:`.tcp_access`): another one is refused with a
line saying why, unless it asked to *observe* (it then gets the device's output and nothing it
sends reaches the device). Bound to anything but loopback, the server requires a token, which
clients give in their URL (``simtcp://HOST:PORT?token=...``).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import logging
import os
import select
import socket
import struct
import sys
import termios
import time
import tty
from collections.abc import Callable

from sim_backend.transports.link import RealTimeDriver, SimLink
from sim_backend.transports.options import SimOptions
from sim_backend.transports.tcp_access import Admission, TcpAccess, is_loopback

TIOCPKT_FLUSHREAD = 0x01
PR_SET_TIMERSLACK = 29
MAX_PENDING = 4096
"""Output kept for a reader that is not keeping up (or not there); older bytes are lost, as on a
serial line nobody listens to, so that a program opening the port later sees current data."""
SPIN_S = 0.0001
"""An answer due this soon is waited for by spinning: a sleep of the OS can end 50-200 us late on a
busy machine, which would be much of a round trip at 1 Mbaud (0.24 ms on the wire). At most this
much CPU per answer (a host commanding at 1 kHz costs the server 10 % of a core in spinning)."""
NOTICE_EVERY_S = 5.0
"""The least wall time between two notices that the device falls behind real time."""

log = logging.getLogger(__name__)


class _Endpoint:
    """One host-side connection: the pty master or a TCP client, with its unsent output."""

    def __init__(self, fd: int, name: str, sock: socket.socket | None = None) -> None:
        self.fd = fd
        self.name = name
        self.sock = sock
        self.pending = bytearray()
        self.dropped = 0

    def queue(self, data: bytes) -> None:
        self.pending += data
        excess = len(self.pending) - MAX_PENDING
        if excess > 0:
            del self.pending[:excess]
            self.dropped += excess

    def flush(self) -> bool:
        """Write what the peer will take now; False if the peer has gone."""
        while self.pending:
            try:
                if self.sock is not None:
                    n = self.sock.send(self.pending)
                else:
                    n = os.write(self.fd, self.pending)
            except BlockingIOError:
                return True
            except OSError as exc:
                return exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK)
            del self.pending[:n]
        return True


class SimServer:
    """Serves one simulated rig on a pty (and TCP) until :meth:`stop` or a disconnect fault."""

    def __init__(
        self,
        options: SimOptions,
        *,
        tcp: tuple[str, int] | None = None,
        token: str | None = None,
        period_s: float = 0.01,
        clock: Callable[[], float] = time.monotonic,
        on_notice: Callable[[str], None] | None = None,
    ) -> None:
        self.options = options
        self.period_s = period_s
        self.clock = clock
        self.on_notice = on_notice or log.warning
        """Where the server says what the user should know (falling behind, a second opener)."""
        self.reset_on_open = options.reset_delay_s > 0.0
        self.link: SimLink = options.build_link(measure_loop=True)
        self.driver = RealTimeDriver(self.link, options.speed, clock, on_behind=self._behind)
        self._stop_r, self._stop_w = os.pipe()
        os.set_blocking(self._stop_w, False)
        self._master, self._slave = os.openpty()
        # Raw on both sides: no echo, no line discipline, 8-bit clean (as a USB serial port).
        tty.setraw(self._slave)
        attrs = termios.tcgetattr(self._slave)
        attrs[3] &= ~termios.ECHO
        termios.tcsetattr(self._slave, termios.TCSANOW, attrs)
        os.set_blocking(self._master, False)
        fcntl.ioctl(self._master, termios.TIOCPKT, struct.pack("i", 1))
        self.path = os.ttyname(self._slave)
        self._pty = _Endpoint(self._master, "pty")
        self._listener: socket.socket | None = None
        self._tcp: TcpAccess[_Endpoint] | None = None
        if tcp is not None:
            self._listener = socket.create_server(tcp, reuse_port=False)
            self._listener.setblocking(False)
            self._tcp = TcpAccess(token, token_required=not is_loopback(tcp[0]))
        self.resets = 0
        self.second_openers = 0
        """How often a program opened the pty while another held it."""
        self.closed = False
        self._notice_at = -float("inf")
        self._notice_mark = (0.0, 0.0)  # (wall, device time) at the last notice

    @property
    def tcp_address(self) -> tuple[str, int] | None:
        """The bound TCP address (the port is chosen by the OS if 0 was asked for)."""
        if self._listener is None:
            return None
        host, port = self._listener.getsockname()[:2]
        return str(host), int(port)

    @property
    def tcp_url(self) -> str | None:
        """The URL a host opens: ``socket://HOST:PORT``, or ``simtcp://...?token=`` with a token."""
        if self._listener is None or self._tcp is None:
            return None
        host, port = self.tcp_address or ("", 0)
        return self._tcp.url(host, port)

    def stop(self) -> None:
        """Ask :meth:`serve` to return (safe from a signal handler or another thread)."""
        with contextlib.suppress(OSError):
            os.write(self._stop_w, b"x")

    def serve(self) -> str:
        """Run until stopped (returns ``"stopped"``) or the cable is pulled (``"disconnected"``)."""
        link, driver = self.link, self.driver
        fine_timer_slack()
        driver.start()
        self._notice_mark = (self.clock(), link.now_s)
        fixed = [self._stop_r, self._master]
        if self._listener is not None:
            fixed.append(self._listener.fileno())
        while True:
            if link.answer_due_s is not None:
                self._send_arrived()  # an answer that is due goes out before the ticks run
            driver.run()
            if link.disconnected:
                return "disconnected"
            self._send_arrived()
            if self._tcp is None:
                clients: list[_Endpoint] = []
                rlist = fixed
                wlist = [self._master] if self._pty.pending else []
            else:
                clients = self._tcp.all()
                rlist = fixed + [ep.fd for ep in clients]
                wlist = [ep.fd for ep in self._endpoints() if ep.pending]
            now = self.clock()
            wake = driver.next_wake(self.period_s)
            answer = link.answer_due_s
            if answer is not None and driver.wall_time(answer) - now <= SPIN_S:
                spin_until(self.clock, driver.wall_time(answer))
                continue
            if answer is not None:
                wake = min(wake, driver.wall_time(answer) - SPIN_S)
            timeout = max(0.0, wake - now)
            if self._tcp is not None:
                timeout = min(timeout, self._tcp.next_deadline(now))
            readable, _writable, _ = select.select(rlist, wlist, [], timeout)
            if self._stop_r in readable:
                return "stopped"
            if self._master in readable:
                self._read_pty()
            if self._listener is not None and self._listener.fileno() in readable:
                self._accept()
            for ep in clients:
                if ep.fd in readable:
                    self._read_client(ep)
            if self._tcp is not None:
                for ep, reply in self._tcp.expire(self.clock()):
                    self._refuse(ep, reply)

    def _send_arrived(self) -> None:
        """Pass on what has reached the host by now; drop a client that has gone."""
        link = self.link
        first = link.next_host_arrival_s()
        now = self.driver.link_time(self.clock())
        if (first is None or first > now) and link.answer_due_s is None:
            if self._tcp is None and not self._pty.pending:
                return  # nothing arrived, nothing waiting
            out = b""
        else:
            out = link.host_take(now)
        for ep in self._endpoints():
            if out:
                ep.queue(out)
            if not ep.flush() and ep is not self._pty:
                self._drop(ep)

    def _endpoints(self) -> list[_Endpoint]:
        """Where the device's output goes: the pty, the controlling client, the observers."""
        if self._tcp is None:
            return [self._pty]
        return [self._pty, *self._tcp.receivers()]

    def _host_bytes(self, data: bytes) -> None:
        if data:
            self.driver.run()  # the device is up to now (it may have slept) before they set off
            if self.link.disconnected:
                return  # the line's disconnect fault came due meanwhile: serve() ends next
            self.link.host_write(data, at_s=self.driver.input_s(self.clock()))

    def _read_pty(self) -> None:
        try:
            data = os.read(self._master, 4096)
        except BlockingIOError:
            return
        except OSError:
            return  # EIO cannot happen while we hold the slave open; be safe anyway
        if not data:
            return
        if data[0] == 0:
            self._host_bytes(data[1:])
        elif data[0] & TIOCPKT_FLUSHREAD:
            # A client opened the port (pyserial flushes its input on open).
            self._check_openers()
            if self.reset_on_open:
                self.driver.run()
                self.link.reset()
                self.resets += 1

    def _check_openers(self) -> None:
        """Say so when more than one other program holds the pty: both would drive the rig."""
        holders = pty_holders(self.path, exclude=os.getpid())
        if len(holders) > 1:
            self.second_openers += 1
            pids = ", ".join(str(pid) for pid in sorted(holders))
            self.on_notice(
                f"eccbridge sim: {self.path} is open in more than one program (pids {pids}): "
                "they share one device and may take each other's answers"
            )

    def _accept(self) -> None:
        assert self._listener is not None and self._tcp is not None
        try:
            sock, addr = self._listener.accept()
        except BlockingIOError:
            return
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        ep = _Endpoint(sock.fileno(), f"tcp {addr[0]}:{addr[1]}", sock)
        if self._tcp.arrive(ep, self.clock()) is Admission.CONTROL:
            self._took_control()

    def _took_control(self) -> None:
        if self.reset_on_open:
            self.driver.run()
            self.link.reset()
            self.resets += 1

    def _read_client(self, ep: _Endpoint) -> None:
        assert ep.sock is not None and self._tcp is not None
        try:
            data = ep.sock.recv(4096)
        except BlockingIOError:
            return
        except OSError:
            data = b""
        if not data:
            self._drop(ep)
            return
        verdict = self._tcp.receive(ep, data, self.clock())
        if verdict.reply is not None:
            with contextlib.suppress(OSError):
                ep.sock.send(verdict.reply)
        if verdict.refused:
            self._drop(ep)
            return
        if verdict.admitted is Admission.CONTROL:
            self._took_control()
        self._host_bytes(verdict.host_bytes)

    def _refuse(self, ep: _Endpoint, reply: bytes) -> None:
        if ep.sock is not None:
            with contextlib.suppress(OSError):
                ep.sock.send(reply)
        self._drop(ep)

    def _drop(self, ep: _Endpoint) -> None:
        if self._tcp is not None:
            self._tcp.leave(ep)
        if ep.sock is not None:
            ep.sock.close()

    def _behind(self, slipped_s: float) -> None:
        """The driver let device time slip: tell, at most every :data:`NOTICE_EVERY_S`."""
        wall = self.clock()
        if wall - self._notice_at < NOTICE_EVERY_S:
            return
        wall0, device0 = self._notice_mark
        rate = (self.link.now_s - device0) / max(wall - wall0, 1e-9)
        self._notice_at = wall
        self._notice_mark = (wall, self.link.now_s)
        self.on_notice(
            f"eccbridge sim: the device falls behind real time (x{rate:.2g} of x"
            f"{self.driver.speed:g} over the last {wall - wall0:.1f} s; "
            f"{self.driver.slipped_s:.3g} s of device time skipped so far); it stays answerable"
            + (
                ", and its telemetry flags CONTROL_OVERRUN"
                if hasattr(self.link.device, "fell_behind")
                else ""
            )
        )

    def close(self) -> None:
        """Close the pty (a client then reads EOF/EIO, like a pulled USB cable) and sockets."""
        if self.closed:
            return
        self.closed = True
        if self._tcp is not None:
            for ep in self._tcp.all():
                self._drop(ep)
        if self._listener is not None:
            self._listener.close()
        for fd in (self._master, self._slave, self._stop_r, self._stop_w):
            with contextlib.suppress(OSError):
                os.close(fd)

    def __enter__(self) -> SimServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def spin_until(clock: Callable[[], float], wall: float) -> None:
    """Busy-wait until ``clock()`` reaches ``wall`` (at most :data:`SPIN_S`)."""
    end = min(wall, clock() + SPIN_S)
    while clock() < end:
        pass


def fine_timer_slack() -> None:
    """Let this thread's sleeps end on time (Linux rounds them up by 50 us by default), so that
    an answer leaves when its last byte is due rather than up to 50 us later."""
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_TIMERSLACK, 1000, 0, 0, 0)  # 1 us


def pty_holders(path: str, exclude: int) -> set[int]:
    """The processes (but ``exclude``) with ``path`` open, from ``/proc`` (empty elsewhere)."""
    holders: set[int] = set()
    try:
        pids = [int(name) for name in os.listdir("/proc") if name.isdigit()]
    except OSError:
        return holders
    for pid in pids:
        if pid == exclude:
            continue
        fd_dir = f"/proc/{pid}/fd"
        try:
            fds = os.listdir(fd_dir)
        except OSError:
            continue
        for fd in fds:
            try:
                if os.readlink(f"{fd_dir}/{fd}") == path:
                    holders.add(pid)
                    break
            except OSError:
                continue
    return holders
