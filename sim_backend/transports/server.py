"""The virtual device served in real time on a pseudo-terminal, and optionally on TCP.

``eccbridge sim`` runs a :class:`SimServer`: any serial program (pyserial, picocom, the eccbridge
CLI) opens the pty's slave path like a real port; a remote host may connect over TCP instead
(pyserial's ``socket://HOST:PORT``). Both see the same device; bytes from either reach it, and
what it sends goes to both.

One thread, no busy loop: ``select`` sleeps until a host byte arrives, a frame in flight to the
host has arrived, or the next batch of control ticks is due (every ``period_s`` of wall time,
2 ms by default), whichever is first. Link time is the wall clock times ``speed``.

Reset on open (``reset_delay_s`` > 0): the master side runs in packet mode (``TIOCPKT``), in
which the kernel reports when the slave's input is flushed. pyserial flushes on open, so the
device reboots then and stays silent ``reset_delay_s``, as an Uno does when the port opens (a
program that flushes its input later resets it too, which a real board would not do).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import select
import socket
import struct
import termios
import time
import tty
from collections.abc import Callable

from sim_backend.transports.link import RealTimeDriver, SimLink
from sim_backend.transports.options import SimOptions

TIOCPKT_FLUSHREAD = 0x01
MAX_PENDING = 4096
"""Output kept for a reader that is not keeping up (or not there); older bytes are lost, as on a
serial line nobody listens to, so that a program opening the port later sees current data."""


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
        period_s: float = 0.002,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.options = options
        self.period_s = period_s
        self.clock = clock
        self.reset_on_open = options.reset_delay_s > 0.0
        self.link: SimLink = options.build_link(measure_loop=True)
        self.driver = RealTimeDriver(self.link, options.speed, clock)
        self._stop_r, self._stop_w = os.pipe()
        os.set_blocking(self._stop_w, False)
        self._master, self._slave = os.openpty()
        # Raw on both sides: no echo, no line discipline, 8-bit clean (as a USB serial port).
        tty.setraw(self._slave)
        attrs = termios.tcgetattr(self._slave)
        attrs[3] &= ~termios.ECHO
        termios.tcsetattr(self._slave, termios.TCSANOW, attrs)
        os.set_blocking(self._master, False)
        if self.reset_on_open:
            fcntl.ioctl(self._master, termios.TIOCPKT, struct.pack("i", 1))
        self.path = os.ttyname(self._slave)
        self._pty = _Endpoint(self._master, "pty")
        self._listener: socket.socket | None = None
        self._client: _Endpoint | None = None
        if tcp is not None:
            self._listener = socket.create_server(tcp, reuse_port=False)
            self._listener.setblocking(False)
        self.resets = 0
        self.closed = False

    @property
    def tcp_address(self) -> tuple[str, int] | None:
        """The bound TCP address (the port is chosen by the OS if 0 was asked for)."""
        if self._listener is None:
            return None
        host, port = self._listener.getsockname()[:2]
        return str(host), int(port)

    def stop(self) -> None:
        """Ask :meth:`serve` to return (safe from a signal handler or another thread)."""
        with contextlib.suppress(OSError):
            os.write(self._stop_w, b"x")

    def serve(self) -> str:
        """Run until stopped (returns ``"stopped"``) or the cable is pulled (``"disconnected"``)."""
        link, driver = self.link, self.driver
        driver.start()
        while True:
            driver.catch_up()
            if link.disconnected:
                return "disconnected"
            out = link.to_host.take(driver.link_time(self.clock()))
            endpoints = [self._pty] if self._client is None else [self._pty, self._client]
            for ep in endpoints:
                if out:
                    ep.queue(out)
                if not ep.flush() and ep is self._client:
                    self._drop_client()
            rlist = [self._stop_r, self._master]
            if self._listener is not None:
                rlist.append(self._listener.fileno())
            if self._client is not None:
                rlist.append(self._client.fd)
            wlist = [ep.fd for ep in endpoints if ep.pending]
            timeout = max(0.0, driver.next_wake(self.period_s) - self.clock())
            readable, writable, _ = select.select(rlist, wlist, [], timeout)
            if self._stop_r in readable:
                return "stopped"
            if self._master in readable:
                self._read_pty()
            if self._listener is not None and self._listener.fileno() in readable:
                self._accept()
            if self._client is not None and self._client.fd in readable:
                self._read_client()
            del writable  # flushed at the top of the loop

    def _host_bytes(self, data: bytes) -> None:
        if data:
            self.driver.catch_up()
            self.link.host_write(data, at_s=self.driver.link_time(self.clock()))

    def _read_pty(self) -> None:
        try:
            data = os.read(self._master, 4096)
        except BlockingIOError:
            return
        except OSError:
            return  # EIO cannot happen while we hold the slave open; be safe anyway
        if not self.reset_on_open:
            self._host_bytes(data)
            return
        if not data:
            return
        if data[0] == 0:
            self._host_bytes(data[1:])
        elif data[0] & TIOCPKT_FLUSHREAD:
            # A client opened the port (pyserial flushes its input on open): the board resets.
            self.driver.catch_up()
            self.link.reset()
            self.resets += 1

    def _accept(self) -> None:
        assert self._listener is not None
        try:
            sock, _addr = self._listener.accept()
        except BlockingIOError:
            return
        if self._client is not None:
            self._drop_client()  # one remote host at a time: the newest wins
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._client = _Endpoint(sock.fileno(), "tcp", sock)
        if self.reset_on_open:
            self.driver.catch_up()
            self.link.reset()
            self.resets += 1

    def _read_client(self) -> None:
        assert self._client is not None and self._client.sock is not None
        try:
            data = self._client.sock.recv(4096)
        except BlockingIOError:
            return
        except OSError:
            data = b""
        if not data:
            self._drop_client()
            return
        self._host_bytes(data)

    def _drop_client(self) -> None:
        if self._client is not None and self._client.sock is not None:
            self._client.sock.close()
        self._client = None

    def close(self) -> None:
        """Close the pty (a client then reads EOF/EIO, like a pulled USB cable) and sockets."""
        if self.closed:
            return
        self.closed = True
        self._drop_client()
        if self._listener is not None:
            self._listener.close()
        for fd in (self._master, self._slave, self._stop_r, self._stop_w):
            with contextlib.suppress(OSError):
                os.close(fd)

    def __enter__(self) -> SimServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
