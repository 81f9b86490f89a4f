"""Who may drive the simulated rig over TCP: one controlling client, observers, a token.

A serial port has one owner; a TCP port would take any number of them, and the newest client
would silently take the rig over (or ``eccbridge stop`` from a second one would stop the first
one's run). So the server admits one *controlling* client at a time and refuses another with a
line that says why; a client that asks to *observe* gets the device's output and nothing it sends
reaches the device. Bound to anything but loopback, the server requires a token.

A client says what it wants in a first line, the *preamble*, before any protocol byte::

    ECCBRIDGE-SIM token=SECRET mode=control\\n        (or mode=observe)

and the server answers ``ECCBRIDGE-SIM OK control`` (or ``OK observe``) or ``ECCBRIDGE-SIM ERROR
<why>`` and closes. ``simtcp://HOST:PORT?token=SECRET&mode=observe`` (:mod:`.protocol_simtcp`)
sends it for pyserial programs. Without a token (loopback) the preamble is optional, so
pyserial's own ``socket://HOST:PORT`` keeps working: a client whose first bytes are not a
preamble controls the rig if nobody else does. The preamble cannot be mistaken for protocol
bytes: a frame would have to start with these 14 bytes, and a host starts with a zero byte.
"""

from __future__ import annotations

import hmac
import ipaddress
import math
import secrets
import urllib.parse
from dataclasses import dataclass
from enum import Enum
from typing import Generic, TypeVar

MAGIC = b"ECCBRIDGE-SIM "
"""The first bytes of a preamble and of the server's answer to it."""
MAX_PREAMBLE = 512
PREAMBLE_WAIT_S = 2.0
"""How long a client that must say who it is (token, or a second client) has to send its line."""
MAX_OBSERVERS = 8
MODES = ("control", "observe")

_E = TypeVar("_E")


class Admission(Enum):
    """Where a connection stands."""

    PENDING = "pending"
    CONTROL = "control"
    OBSERVE = "observe"


@dataclass(frozen=True, slots=True)
class Verdict:
    """What to do with bytes a client sent: forward ``host_bytes``, send ``reply``, drop it."""

    host_bytes: bytes = b""
    reply: bytes | None = None
    refused: bool = False
    admitted: Admission | None = None
    """Set when these bytes made the client the controller or an observer."""


def is_loopback(host: str) -> bool:
    """Whether ``host`` (as given to bind) is a loopback address or ``localhost``."""
    if host in ("localhost", ""):
        return host == "localhost"
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def new_token() -> str:
    """A token for a server bound beyond loopback (URL-safe, 128 bits)."""
    return secrets.token_urlsafe(16)


def preamble(token: str | None, mode: str) -> bytes:
    """The line a client sends first (:mod:`.protocol_simtcp`)."""
    words = [f"mode={mode}"]
    if token:
        words.insert(0, f"token={token}")
    return MAGIC + " ".join(words).encode("ascii") + b"\n"


def answer(text: str) -> bytes:
    """The server's one-line answer to a preamble (or its reason to refuse a client)."""
    return MAGIC + text.encode("ascii", "replace") + b"\n"


class _Client:
    """A connection whose first bytes are still to be looked at."""

    __slots__ = ("buf", "deadline")

    def __init__(self, deadline: float) -> None:
        self.deadline = deadline
        self.buf = b""


class TcpAccess(Generic[_E]):
    """The admission rules over connection handles ``_E`` (the server's endpoints)."""

    def __init__(self, token: str | None, *, token_required: bool) -> None:
        if token_required and not token:
            token = new_token()
        self.token = token
        self.controller: _E | None = None
        self.observers: list[_E] = []
        self._pending: dict[_E, _Client] = {}
        self._fresh: dict[_E, _Client] = {}  # a controller whose first bytes are still to come
        self.refused = 0
        """Clients turned away (busy, bad token)."""

    def url(self, host: str, port: int) -> str:
        """What a host opens: pyserial's ``socket://`` without a token, else ``simtcp://``."""
        if self.token is None:
            return f"socket://{host}:{port}"
        query = urllib.parse.urlencode({"token": self.token})
        return f"simtcp://{host}:{port}?{query}"

    def arrive(self, ep: _E, now: float) -> Admission:
        """A new connection: it controls at once when that needs no token and nobody controls."""
        if self.token is None and self.controller is None:
            self.controller = ep
            self._fresh[ep] = _Client(now)
            return Admission.CONTROL
        self._pending[ep] = _Client(now + PREAMBLE_WAIT_S)
        return Admission.PENDING

    def receive(self, ep: _E, data: bytes, now: float) -> Verdict:
        """Bytes from ``ep``: the device's, a preamble, or nothing (an observer's)."""
        client = self._fresh.get(ep) or self._pending.get(ep)
        if client is None:
            return Verdict(host_bytes=data if ep is self.controller else b"")
        client.buf += data
        buf = client.buf
        if not buf.startswith(MAGIC[: len(buf)]):
            # Protocol bytes, no preamble: fine for a fresh controller, or for a pending client
            # when no token is needed and the controller has gone meanwhile.
            if ep in self._fresh:
                del self._fresh[ep]
                return Verdict(host_bytes=buf)
            if self.token is None and self.controller is None:
                del self._pending[ep]
                self.controller = ep
                return Verdict(host_bytes=buf, admitted=Admission.CONTROL)
            return self._refuse(ep, self._why_pending())
        end = buf.find(b"\n")
        if end < 0:
            if len(buf) > MAX_PREAMBLE:
                return self._refuse(ep, "preamble too long")
            return Verdict()
        line, rest = buf[len(MAGIC) : end], buf[end + 1 :]
        return self._decide(ep, line, rest)

    def _decide(self, ep: _E, line: bytes, rest: bytes) -> Verdict:
        words = dict(w.split("=", 1) for w in line.decode("ascii", "replace").split() if "=" in w)
        mode = words.get("mode", "control")
        if mode not in MODES:
            return self._refuse(ep, f"unknown mode {mode!r} (control or observe)")
        if self.token is not None and not hmac.compare_digest(
            words.get("token", "").encode(), self.token.encode()
        ):
            return self._refuse(ep, "wrong or missing token (give it in the URL: ?token=...)")
        self._fresh.pop(ep, None)
        self._pending.pop(ep, None)
        if mode == "observe":
            if self.controller is ep:
                self.controller = None
            if len(self.observers) >= MAX_OBSERVERS:
                return self._refuse(ep, f"already {MAX_OBSERVERS} observers")
            self.observers.append(ep)
            return Verdict(reply=answer("OK observe"), admitted=Admission.OBSERVE)
        if self.controller is not None and self.controller is not ep:
            return self._refuse(ep, self._busy())
        newly = self.controller is None
        self.controller = ep
        return Verdict(
            host_bytes=rest,
            reply=answer("OK control"),
            admitted=Admission.CONTROL if newly else None,
        )

    def _busy(self) -> str:
        return (
            "busy: another client controls this simulated rig; one at a time "
            "(add mode=observe to the simtcp:// URL to watch)"
        )

    def _why_pending(self) -> str:
        if self.token is not None:
            return "this simulator needs a token: open simtcp://HOST:PORT?token=..."
        return self._busy()

    def _refuse(self, ep: _E, why: str) -> Verdict:
        self.refused += 1
        self.leave(ep)
        return Verdict(reply=answer(f"ERROR {why}"), refused=True)

    def expire(self, now: float) -> list[tuple[_E, bytes]]:
        """Pending clients whose time to say who they are has run out, with the reason."""
        late = [ep for ep, c in self._pending.items() if now >= c.deadline]
        out = []
        for ep in late:
            v = self._refuse(ep, self._why_pending())
            assert v.reply is not None
            out.append((ep, v.reply))
        return out

    def next_deadline(self, now: float) -> float:
        """Seconds until the next pending client's time runs out (inf if none is pending)."""
        if not self._pending:
            return math.inf
        return max(0.0, min(c.deadline for c in self._pending.values()) - now)

    def receivers(self) -> list[_E]:
        """Who gets the device's output: the controller and the observers."""
        head = [] if self.controller is None else [self.controller]
        return head + self.observers

    def all(self) -> list[_E]:
        """Every open connection."""
        return [*self.receivers(), *self._pending]

    def leave(self, ep: _E) -> None:
        """``ep`` has gone (or is being dropped)."""
        if self.controller is ep:
            self.controller = None
        if ep in self.observers:
            self.observers.remove(ep)
        self._pending.pop(ep, None)
        self._fresh.pop(ep, None)
