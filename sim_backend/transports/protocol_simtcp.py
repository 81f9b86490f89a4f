"""pyserial URL handler for ``simtcp://HOST:PORT?token=T&mode=observe``: ``eccbridge sim --tcp``.

pyserial's own ``socket://HOST:PORT`` cannot carry a token, so a simulator bound beyond loopback
(which requires one, :mod:`.tcp_access`) is reached through this scheme instead: it is
``socket://`` plus a first line saying who the client is (the token, ``mode=control`` or
``mode=observe``). Opening fails with the server's reason (busy, wrong token) as a
:class:`serial.SerialException`, which the eccbridge CLI reports in one line.
"""

from __future__ import annotations

import select
import socket
import time
import urllib.parse
from typing import Any

from serial.serialutil import SerialException
from serial.urlhandler import protocol_socket

from sim_backend.transports.tcp_access import MAGIC, MODES, preamble

ANSWER_TIMEOUT_S = 3.0


class Serial(protocol_socket.Serial):
    """A ``socket://`` port that introduces itself to ``eccbridge sim`` first."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._token: str | None = None
        self._mode = "control"
        super().__init__(*args, **kwargs)

    def from_url(self, url: str) -> tuple[str, int]:
        """Host and port of ``simtcp://HOST:PORT[?token=T][&mode=control|observe]``."""
        parts = urllib.parse.urlsplit(url)
        if parts.scheme.lower() != "simtcp":
            raise SerialException(f"not a simtcp:// URL: {url!r}")
        query = urllib.parse.parse_qs(parts.query, keep_blank_values=True)
        for name in query:
            if name not in ("token", "mode"):
                raise SerialException(f"simtcp:// takes token= and mode=, not {name!r}")
        self._token = query.get("token", [None])[-1]
        self._mode = query.get("mode", ["control"])[-1]
        if self._mode not in MODES:
            raise SerialException(f"simtcp:// mode must be control or observe, got {self._mode!r}")
        try:
            port = parts.port
        except ValueError as exc:
            raise SerialException(f"bad simtcp:// URL {url!r}: {exc}") from None
        if not parts.hostname or port is None:
            raise SerialException(f"simtcp:// wants HOST:PORT, got {url!r}")
        return parts.hostname, port

    def open(self) -> None:
        """Connect, introduce ourselves, and wait for the server's yes or its reason for no."""
        super().open()
        try:
            self._connection().sendall(preamble(self._token, self._mode))
            line = self._answer_line()
        except (OSError, SerialException):
            self.close()
            raise
        text = line[len(MAGIC) :].decode("ascii", "replace").strip()
        if not text.startswith("OK"):
            self.close()
            reason = text.removeprefix("ERROR").strip() or "refused"
            raise SerialException(f"eccbridge sim refused the connection: {reason}")

    def _connection(self) -> socket.socket:
        """The socket pyserial's handler opened."""
        sock: socket.socket = self._socket  # type: ignore[attr-defined]
        return sock

    def _answer_line(self) -> bytes:
        """The server's answer (device bytes sent before it belong to no session: skipped)."""
        buf = b""
        deadline = time.monotonic() + ANSWER_TIMEOUT_S
        while True:
            start = buf.find(MAGIC)
            if start >= 0 and buf.find(b"\n", start) >= 0:
                return buf[start : buf.index(b"\n", start)]
            left = deadline - time.monotonic()
            if left <= 0:
                raise SerialException(f"{self.portstr}: no answer from eccbridge sim")
            sock = self._connection()
            ready, _, _ = select.select([sock], [], [], left)
            if ready:
                chunk = sock.recv(4096)
                if not chunk:
                    raise SerialException(f"{self.portstr}: closed by the server")
                buf += chunk
