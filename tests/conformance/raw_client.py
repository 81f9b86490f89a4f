"""A small raw protocol client for the conformance suite: frames in and out, nothing clever.

It depends only on :mod:`eccbridge.protocol` and a pyserial-like port (``read``, ``write``,
``timeout``, ``in_waiting``), never on a host rig client, so the suite checks the *device*, and a
bug in the host library cannot hide one in the device. Every received frame is kept in
:attr:`RawClient.log` in arrival order, so tests can reason about what came before what.

Time: ``clock`` is the backend's notion of "seconds passing": the wall clock for real-time
backends, device time for the lockstep URL (where time advances only inside ``read``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, TypeVar

from eccbridge import protocol as p
from eccbridge.rig.ports import SerialPort

M = TypeVar("M")


Port = SerialPort
"""What the suite needs from a port: what the rig client needs."""


class ConformanceError(AssertionError):
    """The device did not answer as the protocol requires."""


class RawClient:
    """Stop-and-wait commands, raw frames, and waiting for telemetry or events."""

    def __init__(
        self,
        port: Port,
        clock: Callable[[], float] = time.monotonic,
        *,
        answer_timeout_s: float = 0.5,
    ) -> None:
        self.port = port
        self.clock = clock
        self.answer_timeout_s = answer_timeout_s
        self.decoder = p.StreamDecoder()
        self.log: list[p.Frame] = []
        self._unread = 0  # index in log of the first frame not yet returned by next_frame
        self.seq = 100
        self.keepalive_s: float | None = 0.1
        self._last_tx = clock()

    # ------------------------------------------------------------------ sending

    def next_seq(self) -> int:
        """A fresh command sequence number."""
        self.seq = (self.seq + 1) & 0xFFFF
        return self.seq

    def send(self, msg: Any, seq: int | None = None, flags: int = 0) -> int:
        """Send one message; returns its seq."""
        seq = self.next_seq() if seq is None else seq
        self.write(p.encode(msg, seq, flags))
        return seq

    def write(self, data: bytes) -> None:
        """Raw bytes to the device."""
        self.port.write(data)
        self._last_tx = self.clock()

    # ------------------------------------------------------------------ receiving

    def pump(self, timeout_s: float) -> list[p.Frame]:
        """Read what arrives within ``timeout_s`` (returns at the first bytes); decode it."""
        self.port.timeout = max(0.0, timeout_s)
        size = max(1, self.port.in_waiting)
        frames = self.decoder.feed(self.port.read(size))
        self.log.extend(frames)
        return frames

    def wait_for(
        self,
        pred: Callable[[p.Frame], bool],
        timeout_s: float,
        *,
        keepalive: bool = True,
    ) -> p.Frame | None:
        """The first frame from now on (not yet consumed) matching ``pred``, or None."""
        deadline = self.clock() + timeout_s
        while True:
            while self._unread < len(self.log):
                frame = self.log[self._unread]
                self._unread += 1
                if pred(frame):
                    return frame
            now = self.clock()
            if now >= deadline:
                return None
            if (
                keepalive
                and self.keepalive_s is not None
                and now - self._last_tx >= self.keepalive_s
            ):
                self.send(p.Heartbeat())
            self.pump(min(deadline - now, 0.02))

    def skip_to_end(self, settle_s: float = 0.0) -> None:
        """Read for ``settle_s`` and mark everything received as consumed."""
        if settle_s > 0:
            self.wait_for(lambda f: False, settle_s)
        self._unread = len(self.log)

    def answer(self, seq: int, type_: int, timeout_s: float | None = None) -> p.Frame:
        """The ACK/NACK (or HELLO_REPLY) for command ``seq`` of type ``type_``."""

        def match(f: p.Frame) -> bool:
            m = f.msg
            if isinstance(m, p.Ack | p.Nack):
                return m.cmd_seq == seq and m.cmd_type == type_
            return type_ == p.MsgType.HELLO and isinstance(m, p.HelloReply) and m.hello_seq == seq

        start = self._unread
        frame = self.wait_for(
            match, self.answer_timeout_s if timeout_s is None else timeout_s, keepalive=False
        )
        if frame is None:
            raise ConformanceError(
                f"no answer to {p.MsgType(type_).name} seq {seq} "
                f"(received: {[f.type.name for f in self.log[start:]]})"
            )
        return frame

    def command(self, msg: Any, seq: int | None = None, flags: int = 0) -> p.Ack | p.Nack:
        """Send a command and return its ACK or NACK."""
        seq = self.send(msg, seq, flags)
        frame = self.answer(seq, p.message_type(msg))
        assert isinstance(frame.msg, p.Ack | p.Nack)
        return frame.msg

    def ack(self, msg: Any) -> p.Ack:
        """Send a command that must be accepted."""
        ans = self.command(msg)
        if not isinstance(ans, p.Ack):
            raise ConformanceError(f"{type(msg).__name__} refused: {ans}")
        return ans

    def nack(self, msg: Any) -> p.Nack:
        """Send a command that must be refused."""
        ans = self.command(msg)
        if not isinstance(ans, p.Nack):
            raise ConformanceError(f"{type(msg).__name__} accepted, expected a NACK: {ans}")
        return ans

    def hello(
        self, version: int = p.PROTOCOL_VERSION, schema: int = p.SCHEMA_HASH, tries: int = 3
    ) -> p.HelloReply:
        """HELLO, answered with HELLO_REPLY; repeated while unanswered, as spec §3 has the host
        do (a board still in its setup() drops what it receives)."""
        for attempt in range(tries):
            seq = self.send(p.Hello(version, schema))
            try:
                frame = self.answer(seq, p.MsgType.HELLO)
            except ConformanceError:
                if attempt + 1 == tries:
                    raise
                continue
            assert isinstance(frame.msg, p.HelloReply)
            return frame.msg
        raise AssertionError("unreachable")

    def messages(self, cls: type[M], timeout_s: float, count: int) -> list[M]:
        """The next ``count`` messages of type ``cls`` (fewer if ``timeout_s`` runs out)."""
        out: list[M] = []
        deadline = self.clock() + timeout_s
        while len(out) < count:
            frame = self.wait_for(lambda f: isinstance(f.msg, cls), deadline - self.clock())
            if frame is None:
                break
            out.append(frame.msg)  # type: ignore[arg-type]
        return out

    def telemetry(self, timeout_s: float = 1.0) -> p.Telemetry:
        """The next TELEMETRY frame."""
        got = self.messages(p.Telemetry, timeout_s, 1)
        if not got:
            raise ConformanceError(f"no telemetry within {timeout_s} s")
        return got[0]

    def mark(self) -> int:
        """A position in the received log, for :meth:`event`'s ``since``."""
        return len(self.log)

    def event(
        self, code: int, timeout_s: float, *, keepalive: bool = True, since: int | None = None
    ) -> p.Event | None:
        """The next EVENT with this code, or None.

        ``since`` (a :meth:`mark`) also accepts such an event received from that point on even if
        a later wait already passed over it: an ESTOP acts in the receive interrupt, so its event
        may come before the ACK that :meth:`ack` waited for.
        """
        if since is not None:
            for frame in self.log[since : self._unread]:
                if isinstance(frame.msg, p.Event) and frame.msg.event == code:
                    return frame.msg
        frame = self.wait_for(
            lambda f: isinstance(f.msg, p.Event) and f.msg.event == code,
            timeout_s,
            keepalive=keepalive,
        )
        return None if frame is None else frame.msg  # type: ignore[return-value]

    def normalize(self) -> p.HelloReply:
        """Bring a device shared between tests to a known state: session, motors off, quiet."""
        self.write(b"\0")
        reply = self.hello()
        self.ack(p.Stop())
        self.ack(p.ClearEstop())
        self.ack(p.SetTelemetry(0, 0))
        self.ack(p.SetWatchdog(500))
        self.command(p.SetSync(0, 0))  # off; a device without a sync output refuses it
        self.skip_to_end(0.05)
        return reply
