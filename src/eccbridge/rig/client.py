"""The rig client: one open device, its reader thread, commands with acknowledgement, safety.

Threads (all joined by :meth:`Rig.close`, none daemon):

* the **reader** blocks on the port (``read`` with a short timeout, never a sleep loop), feeds the
  :class:`~eccbridge.protocol.StreamDecoder`, matches answers to the waiting command, turns
  telemetry into :class:`~.samples.Sample` s for the listeners, and sends the **heartbeats**. The
  heartbeat lives in the reader on purpose: a host that has stopped receiving (hung thread, dead
  port) then also stops feeding the device's watchdog, which stops the wheels; and on the lockstep
  ``sim://`` URL, where device time passes only while the host reads, the heartbeat keeps pace with
  device time.
* the **reconnector** (only with ``reconnect=True``) waits for a lost port, reopens it, redoes the
  handshake and restores the last commanded state.

Time: :meth:`Rig.clock` is the wall clock, except on a lockstep ``sim://`` port where it is the
device's time; every timeout of this module (acknowledgements, handshake, reset wait, heartbeat)
is measured with it, so the same code is correct in real time and in lockstep.

Command timeout: unless set, it follows the measured round trip (:class:`~.timing.RoundTrip`,
RFC 6298's estimator, never below 100 ms), so a radio link or a USB hub with 50 ms each way
works as a direct cable does.

The device stopping: a device whose host watchdog tripped (``EVENT(HOST_TIMEOUT)`` or the flag on
a telemetry frame) has stopped the wheels and aborted its profiles, and a simulated device whose
model stopped (its ground truth carries no contact forces) moves nothing any more; either ends
the session's work: :meth:`Rig.check` and every wait raise :class:`~.errors.HostTimeoutError` or
:class:`~.errors.ModelStoppedError` from then on (``stop()`` and closing still work).
"""

from __future__ import annotations

import collections
import contextlib
import logging
import math
import threading
import time
import types
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from types import TracebackType

import serial

from eccbridge import protocol as p
from eccbridge.errors import EccbridgeError, UsageError
from eccbridge.rig import interrupt, settings
from eccbridge.rig.errors import (
    DeviceRefusedError,
    HostTimeoutError,
    ModelStoppedError,
    ProtocolMismatchError,
    RigConnectionError,
    RigTimeoutError,
)
from eccbridge.rig.nack import describe_nack
from eccbridge.rig.ports import (
    DEFAULT_BAUD,
    READ_TIMEOUT_S,
    SerialPort,
    device_clock,
    is_url,
    open_port,
)
from eccbridge.rig.samples import DeviceInfo, RigStats, Sample, TimeUnwrapper
from eccbridge.rig.timing import RoundTrip

log = logging.getLogger(__name__)

UNO_RESET_S = 1.7
"""An Uno's bootloader keeps the board silent this long after the port opens (spec §3)."""
HELLO_INTERVAL_S = 0.25
READ_CHUNK = 2048
"""Most bytes the reader takes at once (about 20 telemetry frames with their ground truth)."""
DEFAULT_TELEMETRY_HZ = 100
"""The rate :meth:`Rig.subscribe` starts when telemetry is off."""

SampleListener = Callable[[Sample], None]
EventListener = Callable[[p.Event], None]


def _same(a: object, b: object) -> bool:
    """The same listener: the same object, or the same bound method fetched twice."""
    bound = (types.MethodType, types.BuiltinMethodType)
    return a is b or (isinstance(a, bound) and isinstance(b, bound) and a == b)


@dataclass
class _Pending:
    """A command waiting for its answer."""

    seq: int
    type: int
    answer: p.Ack | p.Nack | p.HelloReply | p.Settings | None = None
    heartbeat: bool = False
    deadline: float = 0.0
    sent_at: float = 0.0
    """Rig time of the first try (the round trip is measured on first tries only, Karn)."""
    tries: int = 0


class SampleQueue:
    """A bounded FIFO of samples fed by the rig's reader; iterate it, or call :meth:`get`.

    When the consumer falls behind, the oldest samples are discarded and counted in
    :attr:`overflows` (the reader never blocks on a slow consumer). Iteration ends when the queue
    is closed or the port is lost.
    """

    def __init__(self, rig: Rig, maxlen: int) -> None:
        if maxlen < 1:
            raise UsageError(f"queue length must be >= 1, got {maxlen}")
        self._rig = rig
        self._items: collections.deque[Sample] = collections.deque(maxlen=maxlen)
        self._closed = False
        self.overflows = 0

    def __call__(self, sample: Sample) -> None:
        if len(self._items) == self._items.maxlen:
            self.overflows += 1
        self._items.append(sample)

    def get(self, timeout_s: float = math.inf) -> Sample | None:
        """The next sample, waiting at most ``timeout_s`` rig seconds; None if none came."""
        if not self._items:
            self._rig.wait_for(lambda: bool(self._items) or self._closed, timeout_s)
        try:
            return self._items.popleft()
        except IndexError:
            return None

    def close(self) -> None:
        """Stop receiving; a blocked :meth:`get` returns what is left, then None."""
        self._rig.remove_listener(self)
        self._closed = True
        self._rig.notify()

    def __iter__(self) -> Iterator[Sample]:
        """The samples until the queue is closed; a lost port or a stopped device raises."""
        while True:
            sample = self.get()
            if sample is None:
                if not self._closed:
                    self._rig.check()
                return
            yield sample

    def __enter__(self) -> SampleQueue:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class _Waiter:
    """A thread waiting for the rig: its condition and its deadline on the rig's clock."""

    pred: Callable[[], bool]
    deadline: float
    done: bool = False
    exchange: bool = False
    """Part of a command's exchange: a device that stopped does not end it (STOP must get
    through, and on a lockstep port the answer needs the wait to let device time pass)."""


class Rig:
    """An open rig. Use :meth:`open` (or the context manager) rather than the constructor.

    Example::

        with Rig.open("sim://?mu=0.3") as rig:
            rig.set_telemetry(100)
            rig.set_duty(d0=1.0)
            rig.sleep(2.0)
        # the wheels are stopped here, whatever happened in the block
    """

    def __init__(
        self,
        port_name: str,
        opener: Callable[[], SerialPort],
        *,
        command_timeout_s: float | None = None,
        retries: int = 3,
        reconnect: bool = False,
        reconnect_timeout_s: float = 10.0,
    ) -> None:
        if command_timeout_s is not None and not (
            math.isfinite(command_timeout_s) and command_timeout_s > 0
        ):
            raise UsageError(f"command timeout must be a number > 0 s, got {command_timeout_s}")
        if retries < 0:
            raise UsageError(f"retries must be >= 0, got {retries}")
        if not (math.isfinite(reconnect_timeout_s) and reconnect_timeout_s >= 0):
            raise UsageError(f"reconnect timeout must be >= 0 s, got {reconnect_timeout_s}")
        self.port_name = port_name
        self._opener = opener
        self.round_trip = RoundTrip(fixed_s=command_timeout_s)
        self.retries = retries
        self.reconnect_enabled = reconnect
        self.reconnect_timeout_s = reconnect_timeout_s
        self.stats = RigStats()
        self.info: DeviceInfo | None = None
        self.latest: Sample | None = None
        self.listener_error: BaseException | None = None

        self._cv = threading.Condition()
        self._cmd_lock = threading.Lock()
        self._write_lock = threading.Lock()
        self._seq = 0
        self._pendings: dict[tuple[int, int], _Pending] = {}
        self._hb: _Pending | None = None
        self._heartbeats_paused = False
        self._trip_expected = False  # heartbeats_paused() until the next command is answered
        self._hb_interval_s = 0.1
        self._session = False
        self._booted = False
        self._closing = False
        self._stopping = False  # close() has begun: the device's stop no longer ends waits
        self._armed = False  # the HELLO_REPLY of this session arrived: the device listens to us
        self._lost: BaseException | None = None
        self._fatal: EccbridgeError | None = None
        self._device_stop: EccbridgeError | None = None
        self._cmd_waiting = 0  # commands waiting for the channel: heartbeats give way to them
        self._moving = False  # a motion command or a profile is in force (the watchdog stops it)
        self._idle_trip_logged = False
        self._listeners: tuple[SampleListener, ...] = ()
        self._event_listeners: tuple[EventListener, ...] = ()
        self._decoder = p.StreamDecoder()
        self._unwrap = TimeUnwrapper()
        self._last_tel_seq: int | None = None
        self._held: Sample | None = None
        self._ground_truth = False
        # Last commanded state, restored after a reconnection.
        self._motion: dict[int, tuple[str, float]] = {}
        self._pid: dict[int, p.SetPid] = {}
        self._telemetry_cmd: p.SetTelemetry | None = None
        self._watchdog_cmd: p.SetWatchdog | None = None
        self._sync_cmd: p.SetSync | None = None

        self._waiters: list[_Waiter] = []
        self._port = opener()
        self._set_clock(self._port)
        self._last_tx = self._clock()
        self._reader = threading.Thread(target=self._read_loop, name="eccbridge-reader")
        self._reconnector: threading.Thread | None = None
        self._lost_event = threading.Event()

    # ------------------------------------------------------------------ opening

    @classmethod
    def open(
        cls,
        port: str,
        baud: int = DEFAULT_BAUD,
        *,
        connect_timeout_s: float = 5.0,
        reset_wait_s: float | None = None,
        command_timeout_s: float | None = None,
        retries: int = 3,
        reconnect: bool = False,
        reconnect_timeout_s: float = 10.0,
        stop_on_open: bool = True,
    ) -> Rig:
        """Open ``port`` (device path or URL), wait out the board's reset, handshake.

        ``reset_wait_s``: how long the board may stay silent after the port opens (default
        1.7 s for device paths, as an Uno's bootloader; 0 for URLs); an ``EVENT(BOOT)`` ends the
        wait early. HELLO is then repeated until ``connect_timeout_s`` (counted from the end of
        the wait). A protocol or schema mismatch raises :class:`ProtocolMismatchError` naming
        both sides' versions. With ``stop_on_open`` the wheels are stopped at once, so a rig left
        running by an earlier session does not surprise this one. ``command_timeout_s`` None
        (the default) follows the measured round trip; a number fixes it.
        """
        for what, value in (("connect timeout", connect_timeout_s), ("reset wait", reset_wait_s)):
            if value is not None and not (math.isfinite(value) and value >= 0):
                raise UsageError(f"{what} must be a number >= 0 s, got {value}")
        if reset_wait_s is None:
            reset_wait_s = 0.0 if is_url(port) else UNO_RESET_S
        return cls.connect(
            lambda: open_port(port, baud),
            port,
            connect_timeout_s=connect_timeout_s,
            reset_wait_s=reset_wait_s,
            command_timeout_s=command_timeout_s,
            retries=retries,
            reconnect=reconnect,
            reconnect_timeout_s=reconnect_timeout_s,
            stop_on_open=stop_on_open,
        )

    @classmethod
    def connect(
        cls,
        opener: Callable[[], SerialPort],
        name: str,
        *,
        connect_timeout_s: float = 5.0,
        reset_wait_s: float = 0.0,
        command_timeout_s: float | None = None,
        retries: int = 3,
        reconnect: bool = False,
        reconnect_timeout_s: float = 10.0,
        stop_on_open: bool = True,
    ) -> Rig:
        """Like :meth:`open`, for any pyserial-like port ``opener()`` returns (tests, adapters).

        ``opener`` is called again to reopen the port after a loss when ``reconnect`` is set.
        """
        rig = cls(
            name,
            opener,
            command_timeout_s=command_timeout_s,
            retries=retries,
            reconnect=reconnect,
            reconnect_timeout_s=reconnect_timeout_s,
        )
        try:
            rig._start(connect_timeout_s, reset_wait_s)
            if stop_on_open:
                rig.stop()
        except BaseException:
            rig.close(stop=False)
            raise
        return rig

    def _start(self, connect_timeout_s: float, reset_wait_s: float) -> None:
        self._reader.start()
        self._write(b"\0")  # resynchronise the device's receiver (spec §1)
        self._handshake(connect_timeout_s, reset_wait_s)
        if self.reconnect_enabled:
            self._reconnector = threading.Thread(
                target=self._reconnect_loop, name="eccbridge-reconnect"
            )
            self._reconnector.start()

    def _handshake(self, connect_timeout_s: float, reset_wait_s: float) -> None:
        """Reset wait, HELLO until answered, version check. Caller must own the command lock
        or be the only user of the rig."""
        self._session = False
        self._armed = False
        if reset_wait_s > 0:
            self._wait(lambda: self._booted, reset_wait_s, exchange=True)
        seq = self._next_seq()
        pending = _Pending(seq, p.MsgType.HELLO, sent_at=self._clock())
        key = (seq, int(p.MsgType.HELLO))
        with self._cv:
            self._pendings[key] = pending
        deadline = self._clock() + connect_timeout_s
        frame = p.encode(p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH), seq)
        retrans = p.encode(p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH), seq, p.HeaderFlag.RETRANSMIT)
        try:
            first = True
            while True:
                self._write(frame if first else retrans)
                pending.tries += 1
                first = False
                left = deadline - self._clock()
                if self._wait(
                    lambda: pending.answer is not None,
                    min(HELLO_INTERVAL_S, max(left, 0.0)),
                    exchange=True,
                ):
                    break
                self._raise_if_lost()
                if self._clock() >= deadline:
                    raise RigTimeoutError(
                        f"no answer to HELLO from {self.port_name} within {connect_timeout_s:g} s "
                        "(is it an eccbridge device, at the right baud rate?)"
                    )
        finally:
            with self._cv:
                self._pendings.pop(key, None)
        reply = pending.answer
        assert isinstance(reply, p.HelloReply)
        if reply.protocol_version != p.PROTOCOL_VERSION or reply.schema_hash != p.SCHEMA_HASH:
            raise ProtocolMismatchError(
                f"protocol mismatch: host speaks version {p.PROTOCOL_VERSION} "
                f"(schema 0x{p.SCHEMA_HASH:08X}), device {self.port_name} speaks version "
                f"{reply.protocol_version} (schema 0x{reply.schema_hash:08X}); "
                "update the firmware or the host so that both match"
            )
        self.info = DeviceInfo(self.port_name, reply)
        self._hb_interval_s = max(0.01, reply.watchdog_ms / 1000.0 / 5.0)
        self._session = True

    # ------------------------------------------------------------------ time

    def _set_clock(self, port: SerialPort) -> None:
        """Use ``port``'s clock, continuing from the previous port's (a reopened simulated port
        starts again at 0, and deadlines already set must keep their meaning). A simulated
        device's clock is used in real time too: it runs ``speed`` times the wall clock, or
        slower when the device falls behind, and the device's own watchdog counts on it."""
        clock = device_clock(port)
        self._lockstep = clock is not None and clock.lockstep
        if clock is None:
            self._clock: Callable[[], float] = time.monotonic
            return
        device_now = clock.now_s
        previous = getattr(self, "_clock", None)
        offset = previous() - device_now() if previous is not None else 0.0
        self._clock = lambda: offset + device_now()

    def notify(self) -> None:
        """Wake the threads waiting for the rig so that they look at their conditions again."""
        with self._cv:
            self._settle()
            self._cv.notify_all()

    def clock(self) -> float:
        """Seconds on the rig's clock: wall time, or device time on a lockstep ``sim://`` port."""
        return self._clock()

    @property
    def command_timeout_s(self) -> float:
        """How long one try of a command waits for its answer (fixed, or from the round trip)."""
        return self.round_trip.timeout_s

    @property
    def port(self) -> SerialPort:
        """The open port itself, for tools that look behind it (the simulated camera)."""
        return self._port

    def _settle(self) -> None:
        """Mark the waiters whose condition holds, whose deadline passed, or who must give up.

        The reader calls it after every read, so on a lockstep port a waiter is released at the
        exact device tick its condition became true, before the reader lets more time pass: the
        reader reads only while some waiter is not yet released (PX4-style lockstep: the host's
        own computing takes no device time, and outcomes do not depend on thread scheduling).
        """
        now = self._clock()
        give_up = self._closing or self._fatal is not None
        give_up = give_up or (self._lost is not None and not self.reconnect_enabled)
        device_gone = self._device_stop is not None and not self._stopping
        for w in self._waiters:
            stop = give_up or (device_gone and not w.exchange)
            if not w.done and (stop or now >= w.deadline or w.pred()):
                w.done = True

    def wait_for(self, pred: Callable[[], bool], timeout_s: float) -> bool:
        """Wait until ``pred()`` holds or ``timeout_s`` rig seconds pass; returns ``pred()``.

        Also returns early when the port is lost (without reconnection), the device stopped
        (see the module's notes) or the rig closes. ``pred`` runs on the reader thread too, so it
        must be quick and take no rig lock.
        """
        return self._wait(pred, timeout_s)

    def _wait(self, pred: Callable[[], bool], timeout_s: float, exchange: bool = False) -> bool:
        if not self._stopping:
            interrupt.raise_if_pending()
        w = _Waiter(pred, self._clock() + timeout_s, exchange=exchange)
        with self._cv:
            self._waiters.append(w)
            try:
                self._settle()
                self._cv.notify_all()
                while not w.done:
                    wait = 1.0 if self._lockstep else min(1.0, max(0.0, w.deadline - self._clock()))
                    self._cv.wait(wait)
                    if not self._lockstep or not self._reader.is_alive():
                        self._settle()
                    if not self._stopping:
                        interrupt.raise_if_pending()
            finally:
                self._waiters.remove(w)
        return pred()

    def sleep(self, seconds: float) -> None:
        """Let ``seconds`` pass on the rig's clock (the wheels keep their commands meanwhile).

        Raises :class:`RigConnectionError` if the port is lost meanwhile (and not reconnected).
        """
        self._wait(lambda: self._lost is not None and not self.reconnect_enabled, seconds)
        self.check()

    # ------------------------------------------------------------------ listeners

    def add_listener(self, listener: SampleListener) -> None:
        """Call ``listener(sample)`` on the reader thread for every telemetry sample.

        A listener must be quick (it delays reading); one that raises is removed, and its
        exception is kept in :attr:`listener_error` and raised by :meth:`check`.
        """
        with self._cv:
            self._listeners = (*self._listeners, listener)

    def remove_listener(self, listener: SampleListener) -> None:
        """Stop calling ``listener`` (no error if it was not registered; a bound method given
        again, ``rig.remove_listener(obj.method)``, is the same listener)."""
        with self._cv:
            self._listeners = tuple(x for x in self._listeners if not _same(x, listener))

    def add_event_listener(self, listener: EventListener) -> None:
        """Call ``listener(event)`` on the reader thread for every ``EVENT`` frame."""
        with self._cv:
            self._event_listeners = (*self._event_listeners, listener)

    def remove_event_listener(self, listener: EventListener) -> None:
        """Stop calling ``listener`` for events (no error if it was not registered)."""
        with self._cv:
            self._event_listeners = tuple(
                x for x in self._event_listeners if not _same(x, listener)
            )

    def subscribe(self, maxlen: int = 10_000) -> SampleQueue:
        """A :class:`SampleQueue` receiving every sample from now on (close it when done).

        Telemetry is off until asked for: when it is off, this starts it at
        :data:`DEFAULT_TELEMETRY_HZ` (or the device's highest rate if lower) and logs a warning
        saying so; call :meth:`set_telemetry` first to choose the rate (and ground truth).
        """
        queue = SampleQueue(self, maxlen)
        self.add_listener(queue)
        if self._telemetry_cmd is None or self._telemetry_cmd.rate_hz == 0:
            granted = self.set_telemetry(DEFAULT_TELEMETRY_HZ)
            log.warning(
                "subscribe(): telemetry was off; started it at %d Hz "
                "(call set_telemetry() first to choose the rate)",
                granted,
            )
        return queue

    def check(self) -> None:
        """Raise what went wrong in the background: a lost port, a device that stopped (its
        host watchdog tripped, its model stopped), a failing listener."""
        if self._fatal is not None:
            raise self._fatal
        self._raise_if_lost()
        if self._device_stop is not None:
            raise self._device_stop
        if self.listener_error is not None:
            err = self.listener_error
            if isinstance(err, EccbridgeError):
                raise err
            raise EccbridgeError(f"telemetry listener failed: {err}") from err

    def _raise_if_lost(self) -> None:
        if self._lost is not None and not self.reconnect_enabled:
            raise RigConnectionError(f"lost {self.port_name}: {self._lost}")
        if self._fatal is not None:
            raise self._fatal

    @property
    def connected(self) -> bool:
        """Whether the port is open and a session is established."""
        return self._lost is None and self._session and not self._closing

    @property
    def device_stopped(self) -> EccbridgeError | None:
        """Why the device stopped doing what the host asked (watchdog, model), or None."""
        return self._device_stop

    # ------------------------------------------------------------------ commands

    def _next_seq(self) -> int:
        with self._cv:
            self._seq = (self._seq + 1) & 0xFFFF
            return self._seq

    def _write(self, data: bytes) -> None:
        port = self._port
        try:
            with self._write_lock:
                port.write(data)
                self._last_tx = self._clock()
        except (serial.SerialException, OSError) as exc:
            self._mark_lost(exc)
            raise RigConnectionError(f"lost {self.port_name}: {exc}") from None

    def command(self, msg: p.Message, *, timeout_s: float | None = None) -> p.Ack:
        """Send a command and wait for its ACK (stop and wait, retries with ``RETRANSMIT``).

        Raises :class:`DeviceRefusedError` on a NACK, :class:`RigTimeoutError` when every try
        went unanswered, :class:`RigConnectionError` when the port is lost. ``STOP`` and
        ``ESTOP`` are sent even after the device stopped on its own (see the module's notes).
        """
        answer = self._request(msg, timeout_s)
        assert isinstance(answer, p.Ack), answer
        return answer

    def _request(self, msg: p.Message, timeout_s: float | None = None) -> p.Ack | p.Settings:
        """:meth:`command` for any command: its answer, ``SETTINGS`` for ``GET_SETTINGS``."""
        if isinstance(msg, p.Estop):
            return self._exchange(msg, timeout_s)
        check = self._raise_if_lost if isinstance(msg, p.Stop) else self.check
        check()
        one_exchange = self.command_timeout_s * (self.retries + 1)
        wait_s = max(2.0, 2 * one_exchange)
        wait_s += self.reconnect_timeout_s if self.reconnect_enabled else 0.0
        deadline = time.monotonic() + wait_s
        with self._cv:
            self._cmd_waiting += 1
        try:
            acquired = self._cmd_lock.acquire(blocking=False)
            while not acquired and time.monotonic() < deadline:
                # A heartbeat holds the lock until its ACK, which on a lockstep port needs time
                # to pass: wait on the rig (which lets it pass) rather than on the bare lock. No
                # new heartbeat starts while a command waits (a command feeds the watchdog too).
                self._wait(
                    lambda: not self._cmd_lock.locked(), self.command_timeout_s, exchange=True
                )
                check()
                acquired = self._cmd_lock.acquire(blocking=False)
        finally:
            with self._cv:
                self._cmd_waiting -= 1
        if not acquired:
            raise RigTimeoutError(f"{self.port_name}: command channel busy for {wait_s:g} s")
        try:
            check()
            ack = self._exchange(msg, timeout_s)
        finally:
            self._cmd_lock.release()
        self._remember(msg)
        return ack

    def _exchange(self, msg: p.Message, timeout_s: float | None = None) -> p.Ack | p.Settings:
        """One command's send/wait/retransmit cycle; the caller owns the command lock."""
        timeout = self.command_timeout_s if timeout_s is None else timeout_s
        type_ = p.message_type(msg)
        seq = self._next_seq()
        pending = _Pending(seq, int(type_))
        key = (seq, int(type_))
        with self._cv:
            self._pendings[key] = pending
        try:
            for attempt in range(self.retries + 1):
                if attempt:
                    self.stats.retransmits += 1
                else:
                    pending.sent_at = self._clock()
                pending.tries += 1
                self._write(p.encode(msg, seq, p.HeaderFlag.RETRANSMIT if attempt else 0))
                answered = self._wait(
                    lambda: pending.answer is not None or self._lost is not None,
                    timeout,
                    exchange=True,
                )
                if answered:
                    break
            self.stats.commands += 1
        finally:
            with self._cv:
                self._pendings.pop(key, None)
        answer = pending.answer
        if answer is None:
            if self._lost is not None:
                raise RigConnectionError(f"lost {self.port_name}: {self._lost}")
            raise RigTimeoutError(
                f"no answer to {type_.name} from {self.port_name} after {self.retries + 1} tries "
                f"of {timeout * 1000:.0f} ms"
            )
        if isinstance(answer, p.Nack):
            raise DeviceRefusedError(describe_nack(answer, msg), answer.error)
        assert isinstance(answer, p.Ack | p.Settings)
        return answer

    def _remember(self, msg: p.Message) -> None:
        """Keep what a reconnection must restore."""
        self._trip_expected = False
        if isinstance(msg, p.SetDuty | p.SetSpeed | p.ProfileStart):
            self._moving = True
        elif isinstance(msg, p.Stop | p.Estop):
            self._moving = False
        if isinstance(msg, p.SetDuty | p.SetSpeed):
            kind = "duty" if isinstance(msg, p.SetDuty) else "speed"
            for wheel in (0, 1):
                if msg.mask & (1 << wheel):
                    self._motion[wheel] = (kind, float(msg[1 + wheel]))
        elif isinstance(msg, p.Stop | p.Estop):
            self._motion.clear()
        elif isinstance(msg, p.ProfileStart):
            for wheel in (0, 1):
                if msg.mask & (1 << wheel):
                    self._motion.pop(wheel, None)
        elif isinstance(msg, p.SetPid):
            self._pid[msg.mask] = msg
        elif isinstance(msg, p.SetTelemetry):
            self._telemetry_cmd = msg
        elif isinstance(msg, p.SetWatchdog):
            self._watchdog_cmd = msg
            self._hb_interval_s = max(0.01, msg.timeout_ms / 1000.0 / 5.0)
        elif isinstance(msg, p.SetSync):
            self._sync_cmd = msg if msg.enable else None

    # convenience commands ---------------------------------------------------------------

    def set_duty(self, d0: float | None = None, d1: float | None = None) -> None:
        """Open-loop duty in [-1, 1] for the wheels given (None leaves a wheel as it is)."""
        mask = (d0 is not None) | ((d1 is not None) << 1)
        if not mask:
            raise UsageError("set_duty needs a duty for at least one wheel")
        self.command(p.SetDuty(mask, d0 or 0.0, d1 or 0.0))

    def set_speed(self, s0: float | None = None, s1: float | None = None) -> None:
        """Closed-loop speed setpoints in rad/s for the wheels given."""
        mask = (s0 is not None) | ((s1 is not None) << 1)
        if not mask:
            raise UsageError("set_speed needs a speed for at least one wheel")
        self.command(p.SetSpeed(mask, s0 or 0.0, s1 or 0.0))

    def stop(self) -> None:
        """Both wheels to duty 0, profiles aborted (always accepted by the device)."""
        self.command(p.Stop())

    def estop(self) -> None:
        """Emergency stop: sent at once, even while another command waits for its answer."""
        self.command(p.Estop())
        self._motion.clear()

    def clear_estop(self) -> None:
        """Release the emergency-stop latch; the wheels stay off until commanded."""
        self.command(p.ClearEstop())

    def set_pid(self, mask: int, kp: float, ki: float, kd: float, kff: float) -> None:
        """Speed-controller gains (duty units) of the wheels in ``mask``."""
        self.command(p.SetPid(mask, kp, ki, kd, kff))

    def set_telemetry(self, rate_hz: int, ground_truth: bool = False) -> int:
        """Ask for telemetry at ``rate_hz`` (0 = off); returns the rate granted.

        ``ground_truth`` asks a simulated device for GROUND_TRUTH frames too (when it has the
        capability); samples then carry :attr:`Sample.truth`.
        """
        gt = bool(ground_truth and self.info and self.info.has(p.Capability.GROUND_TRUTH))
        self._ground_truth = gt
        ack = self.command(p.SetTelemetry(rate_hz, int(gt)))
        return ack.value

    def reset_encoders(self, mask: int = p.WheelMask.BOTH) -> None:
        """Zero the encoder counts of the wheels in ``mask``."""
        self.command(p.ResetEncoders(mask))

    def set_watchdog(self, timeout_ms: int) -> None:
        """The device's host-watchdog timeout (50..10000 ms); heartbeats follow it."""
        self.command(p.SetWatchdog(timeout_ms))

    def set_sync(self, enabled: bool, seed: int = 0) -> None:
        """Start or stop the device's sync output, the LED a camera films (docs/protocol.md 3.1).

        Each edge then arrives as ``EVENT(SYNC_EDGE)`` (an event listener sees them) with its
        device time, and ``TELEMETRY.flags`` carries ``SYNC_LED``. ``seed`` (1..65535) fixes the
        pattern, so that :func:`eccbridge.protocol.sync.sync_intervals` can fill in a lost edge;
        0 keeps the device's generator where it is. Raises :class:`UsageError` for a device
        without the capability or a seed out of range.
        """
        if not 0 <= seed <= 0xFFFF:
            raise UsageError(f"sync seed must be 0..65535, not {seed}")
        self._need(p.Capability.SYNC_OUTPUT, "sync output")
        self.command(p.SetSync(int(enabled), seed))

    # settings kept on the device (docs/protocol.md 3.2; names and files: eccbridge.rig.settings)

    def get_settings(self) -> p.SetSettings:
        """The settings record in force on the device."""
        self._need(p.Capability.SETTINGS, "a settings record")
        answer = self._request(p.GetSettings())
        assert isinstance(answer, p.Settings)
        return answer.record()

    def set_settings(self, record: p.SetSettings, *, timeout_s: float = 5.0) -> None:
        """Put ``record`` in force (the device stops both wheels first) and wait until the device
        has stored it (``EVENT(SETTINGS_SAVED)``, within ``timeout_s`` rig seconds)."""
        self._need(p.Capability.SETTINGS, "a settings record")
        settings.check(record)  # the host's checks say more than the device's NACK
        self._store_settings(record, timeout_s)

    def update_settings(
        self, changes: Mapping[str, settings.Value], *, timeout_s: float = 5.0
    ) -> p.SetSettings:
        """Change the named settings (``{"kp0": 0.2, "name": "rig 2"}``), keep the others, store;
        returns the record now in force."""
        record = settings.with_changes(self.get_settings(), changes)
        self._store_settings(record, timeout_s)
        return record

    def reset_settings(self, *, timeout_s: float = 5.0) -> p.SetSettings:
        """The firmware's default settings, in force and stored; returns them."""
        self._need(p.Capability.SETTINGS, "a settings record")
        self._store_settings(None, timeout_s)
        return self.get_settings()

    def _store_settings(self, record: p.SetSettings | None, timeout_s: float) -> None:
        """SET_SETTINGS (RESET_SETTINGS for None), then the wait for SETTINGS_SAVED."""
        saved: list[p.Event] = []

        def listener(ev: p.Event) -> None:
            if ev.event == p.EventCode.SETTINGS_SAVED:
                saved.append(ev)

        self.add_event_listener(listener)  # before the command: the event may follow at once
        try:
            self.command(p.ResetSettings() if record is None else record)
            if not self._wait(lambda: bool(saved) or self._lost is not None, timeout_s):
                raise RigTimeoutError(
                    f"{self.port_name}: the settings are in force but the device did not report "
                    f"them stored within {timeout_s:g} s"
                )
        finally:
            with self._cv:
                self._event_listeners = tuple(x for x in self._event_listeners if x is not listener)
        self.check()
        self._motion.clear()  # the device stopped both wheels
        if self.info is not None:
            stored = record or self.get_settings()
            self.info = DeviceInfo(
                self.info.port,
                self.info.reply._replace(
                    counts_per_rev=stored.counts_per_rev,
                    watchdog_ms=stored.watchdog_ms,
                    settings=int(p.SettingsStatus.STORED),
                ),
            )
            self._hb_interval_s = max(0.01, stored.watchdog_ms / 1000.0 / 5.0)

    def _need(self, cap: p.Capability, what: str) -> None:
        if self.info is not None and not self.info.has(cap):
            raise UsageError(f"{self.port_name}: the device has no {what}")

    def wait_event(self, code: int, timeout_s: float, wheel: int | None = None) -> p.Event | None:
        """The next EVENT with ``code`` (and ``wheel``) within ``timeout_s`` rig seconds."""
        got: list[p.Event] = []

        def listener(ev: p.Event) -> None:
            if ev.event == code and (wheel is None or ev.wheel == wheel) and not got:
                got.append(ev)

        self.add_event_listener(listener)
        try:
            self._wait(lambda: bool(got) or self._lost is not None, timeout_s)
        finally:
            self.remove_event_listener(listener)
        if not got:
            self.check()
        return got[0] if got else None

    # ------------------------------------------------------------------ reader

    def _read_loop(self) -> None:
        """Read, heartbeat, decode and dispatch, in that order, in chunks of at most
        :data:`READ_CHUNK` bytes: a backlog after a stall (a loaded machine) is worked off a few
        frames at a time with a heartbeat check before each chunk, so that the device's watchdog
        hears from the host however long the backlog takes (on main it was checked only after a
        whole backlog)."""
        last = time.monotonic()
        while not self._closing:
            if self._lockstep:
                with self._cv:
                    self._cv.wait_for(
                        lambda: self._closing or any(not w.done for w in self._waiters)
                    )
                if self._closing:
                    break
            port = self._port
            try:
                port.timeout = READ_TIMEOUT_S
                waiting = port.in_waiting
                data = port.read(min(waiting, READ_CHUNK) if waiting > 0 else 1)
            except Exception as exc:  # any failure of the port means it is gone
                if self._closing:
                    break
                self._mark_lost(exc)
                if not self.reconnect_enabled:
                    break
                with self._cv:
                    self._cv.wait_for(lambda: self._lost is None or self._closing)
                continue
            now = time.monotonic()
            self.stats.reader_gap_max_s = max(self.stats.reader_gap_max_s, now - last)
            last = now
            self._heartbeat()
            if data:
                for frame in self._decoder.feed(data):
                    self._dispatch(frame)
                self._sync_decoder_stats()
                self._heartbeat()  # the dispatch may have ended one (its ACK)
            with self._cv:
                self._settle()
                self._cv.notify_all()

    def _sync_decoder_stats(self) -> None:
        st = self._decoder.stats
        self.stats.frames_ok = st.ok
        self.stats.dropped = {c.value: st.count(c) for c in p.DropCause}

    def _mark_lost(self, exc: BaseException) -> None:
        with self._cv:
            if self._lost is None:
                self._lost = exc
                self._lost_event.set()
            self._end_heartbeat()
            self._settle()
            self._cv.notify_all()

    def _end_heartbeat(self) -> None:
        """Forget the heartbeat in flight and give the command lock back (exactly once)."""
        with self._cv:
            hb = self._hb
            if hb is None:
                return
            self._hb = None
            self._pendings.pop((hb.seq, hb.type), None)
            if hb.answer is None:
                self.stats.heartbeats_unanswered += 1
            self._cmd_lock.release()

    @contextlib.contextmanager
    def heartbeats_paused(self) -> Iterator[None]:
        """Send no heartbeats inside the block, so the device's host watchdog can be seen to act
        (``eccbridge check``); commands sent meanwhile still feed it. The trip is asked for, so
        it does not end the session: until the next command is answered it is only logged."""
        self._heartbeats_paused = True
        self._trip_expected = True
        try:
            yield
        finally:
            self._heartbeats_paused = False

    def _heartbeat(self) -> None:
        """Send HEARTBEAT when the link has been quiet for a fifth of the device's watchdog.

        It takes the command lock without blocking (stop and wait holds: a command in flight
        feeds the watchdog by itself) and gives it back when the ACK arrives or after one
        command timeout: a lost heartbeat is not retried as a command is but replaced by the
        next one, so that one lost frame cannot keep the channel closed for most of the
        watchdog's time (on main it held it for all four tries: 0.4 s + 0.1 s of quiet = the
        500 ms watchdog, and one corrupted heartbeat stopped the rig). It never starts while a
        command waits for the channel.
        """
        if not self._session or self._lost is not None or self._heartbeats_paused:
            return
        now = self._clock()
        hb = self._hb
        if hb is not None:
            if now >= hb.deadline:
                self._end_heartbeat()
            return
        if now - self._last_tx < self._hb_interval_s or self._cmd_waiting:
            return
        if not self._cmd_lock.acquire(blocking=False):
            return
        seq = self._next_seq()
        hb = _Pending(seq, int(p.MsgType.HEARTBEAT), heartbeat=True, sent_at=now, tries=1)
        hb.deadline = now + self.command_timeout_s
        with self._cv:
            self._pendings[(seq, hb.type)] = hb
            self._hb = hb
        try:
            self._write(p.encode(p.Heartbeat(), seq))
            self.stats.heartbeats += 1
        except RigConnectionError:
            self._end_heartbeat()

    def _dispatch(self, frame: p.Frame) -> None:
        msg = frame.msg
        if isinstance(msg, p.Telemetry):
            if self._armed and msg.flags & p.TelemetryFlag.HOST_TIMEOUT:
                self._stopped_listening()
            self._on_telemetry(msg)
        elif isinstance(msg, p.GroundTruth):
            if self._armed and not math.isfinite(msg.normal_n):
                self._model_stopped()
            held = self._held
            if held is not None and held.telemetry.t_us == msg.t_us:
                self._held = None
                self._emit(Sample(held.t_s, held.seq, held.telemetry, msg))
        elif isinstance(msg, p.Ack | p.Nack):
            self._answer((msg.cmd_seq, msg.cmd_type), msg)
        elif isinstance(msg, p.HelloReply):
            self._answer((msg.hello_seq, int(p.MsgType.HELLO)), msg)
        elif isinstance(msg, p.Settings):
            self._answer((msg.cmd_seq, int(p.MsgType.GET_SETTINGS)), msg)
        elif isinstance(msg, p.Event):
            self._on_event(msg)

    def _answer(
        self, key: tuple[int, int], msg: p.Ack | p.Nack | p.HelloReply | p.Settings
    ) -> None:
        with self._cv:
            pending = self._pendings.get(key)
            if pending is None or pending.answer is not None:
                return
            pending.answer = msg
            if pending.tries == 1:
                self.round_trip.add(self._clock() - pending.sent_at)
            if isinstance(msg, p.HelloReply):
                self._armed = True  # frames from here on were sent after our HELLO arrived
            if pending.heartbeat:
                self._end_heartbeat()
            self._settle()
            self._cv.notify_all()

    def _on_telemetry(self, tel: p.Telemetry) -> None:
        last = self._last_tel_seq
        if last is not None:
            gap = (tel.tel_seq - last - 1) & 0xFFFF_FFFF
            if gap < 0x8000_0000:
                self.stats.telemetry_lost += gap
        self._last_tel_seq = tel.tel_seq
        self.stats.telemetry += 1
        sample = Sample(self._unwrap(tel.t_us), tel.tel_seq, tel)
        if self._held is not None:  # its GROUND_TRUTH never came
            self._emit(self._held)
            self._held = None
        if self._ground_truth:
            self._held = sample
        else:
            self._emit(sample)

    def _emit(self, sample: Sample) -> None:
        self.latest = sample
        for listener in self._listeners:
            try:
                listener(sample)
            except Exception as exc:  # a listener's bug must not kill the reader
                self.stats.listener_errors += 1
                if self.listener_error is None:
                    self.listener_error = exc
                self.remove_listener(listener)

    def _on_event(self, ev: p.Event) -> None:
        self.stats.events += 1
        if ev.event == p.EventCode.BOOT:
            self._booted = True
            self._last_tel_seq = None
            self._unwrap.reset()
        elif ev.event == p.EventCode.HOST_TIMEOUT:
            self.stats.host_timeouts += 1
            if self._armed:
                self._stopped_listening()
        for listener in self._event_listeners:
            try:
                listener(ev)
            except Exception as exc:  # the same for event listeners
                self.stats.listener_errors += 1
                if self.listener_error is None:
                    self.listener_error = exc

    def _stopped_listening(self) -> None:
        """The device's host watchdog tripped during this session: it stopped the wheels.

        Only an end of the work when something was in force (a motion command or a profile):
        tripped while idle (a host busy importing a large module before its first command), the
        device had nothing to stop and the next frame clears the flag; that is logged only.
        """
        if self._device_stop is not None:
            return
        if self._trip_expected:
            log.info("%s: the device's host watchdog tripped, as asked", self.port_name)
            return
        if not self._moving:
            if not self._idle_trip_logged:
                self._idle_trip_logged = True
                log.info(  # nothing was stopped: not a warning (-v shows it)
                    "%s: the device's host watchdog tripped while its wheels were idle "
                    "(the host was silent for %d ms); nothing was stopped",
                    self.port_name,
                    self.info.reply.watchdog_ms if self.info is not None else 0,
                )
            return
        latest = self.latest
        at = f" at device time {latest.t_s:.3f} s" if latest is not None else ""
        wd = self.info.reply.watchdog_ms if self.info is not None else 0
        self._set_device_stop(
            HostTimeoutError(
                f"{self.port_name}: the device stopped listening{at}: its host watchdog tripped "
                f"(no valid frame from the host for {wd} ms), so it stopped the wheels and "
                f"aborted any profile ({self.stats.heartbeats_unanswered} heartbeats went "
                "unanswered before)"
            )
        )

    def _model_stopped(self) -> None:
        """A simulated device's model stopped: its ground truth has no contact forces."""
        if self._device_stop is not None:
            return
        latest = self.latest
        at = f" at device time {latest.t_s:.3f} s" if latest is not None else ""
        self._set_device_stop(
            ModelStoppedError(
                f"{self.port_name}: the simulated model stopped{at} (its ground truth has no "
                "contact forces: a lifted foot, a singular system or the step budget; the "
                "simulator's log says which); nothing moves any more"
            )
        )

    def _set_device_stop(self, err: EccbridgeError) -> None:
        with self._cv:
            self._device_stop = err
            self._settle()
            self._cv.notify_all()

    # ------------------------------------------------------------------ reconnection

    def _reconnect_loop(self) -> None:
        """Wait for a lost port; reopen, handshake and restore the last commanded state."""
        while True:
            self._lost_event.wait()
            if self._closing:
                return
            with self._cmd_lock:
                try:
                    self._reconnect()
                except EccbridgeError as exc:
                    self._fatal = exc
                    with self._cv:
                        self._settle()
                        self._cv.notify_all()
                    return

    def _reconnect(self) -> None:
        start = time.monotonic()
        with contextlib.suppress(Exception):
            self._port.close()
        while True:
            if self._closing:
                return
            try:
                port = self._opener()
                break
            except RigConnectionError as exc:
                if time.monotonic() - start > self.reconnect_timeout_s:
                    raise RigConnectionError(
                        f"lost {self.port_name} and could not reopen it within "
                        f"{self.reconnect_timeout_s:g} s: {exc}"
                    ) from None
            with self._cv:
                self._cv.wait(0.25)
        self._session = False
        self._armed = False
        self._decoder.reset()
        self._held = None
        self._last_tel_seq = None
        self._unwrap.reset()
        with self._cv:
            self._port = port
            self._set_clock(port)
            self._lost = None
            self._lost_event.clear()
            self._settle()
            self._cv.notify_all()
        self._write(b"\0")
        self._handshake(5.0, 0.0 if is_url(self.port_name) else UNO_RESET_S)
        self.stats.reconnects += 1
        self._restore()

    def _restore(self) -> None:
        """Replay watchdog, gains, last duty/speed per wheel and telemetry after a reconnection."""
        msgs: list[p.Message] = []
        if self._watchdog_cmd is not None:
            msgs.append(self._watchdog_cmd)
        msgs.extend(self._pid.values())
        for wheel, (kind, value) in sorted(self._motion.items()):
            values = (value, 0.0) if wheel == 0 else (0.0, value)
            cls = p.SetDuty if kind == "duty" else p.SetSpeed
            msgs.append(cls(1 << wheel, *values))
        if self._telemetry_cmd is not None:
            msgs.append(self._telemetry_cmd)
        if self._sync_cmd is not None:
            msgs.append(self._sync_cmd)
        for msg in msgs:
            self._exchange(msg)

    # ------------------------------------------------------------------ closing

    def close(self, *, stop: bool = True) -> None:
        """Stop the wheels (best effort when the port is gone), end the threads, close the port.

        Safe to call twice. The wheels are stopped with STOP; if that goes unanswered, ESTOP is
        tried, because the device acts on it on reception even when its command queue is stuck.
        """
        if self._closing:
            return
        self._stopping = True
        if stop and self._session and self._lost is None:
            try:
                self.command(p.Stop())
            except EccbridgeError:
                with contextlib.suppress(EccbridgeError):
                    self._exchange(p.Estop(), 0.05)
            with contextlib.suppress(EccbridgeError):
                if self._telemetry_cmd is not None and self._telemetry_cmd.rate_hz:
                    self.command(p.SetTelemetry(0, 0))
        with self._cv:
            self._closing = True
            self._settle()
            self._cv.notify_all()
        self._lost_event.set()
        if self._reader.is_alive():
            self._reader.join()
        if self._reconnector is not None and self._reconnector is not threading.current_thread():
            self._reconnector.join()
        with contextlib.suppress(Exception):
            self._port.close()

    def __enter__(self) -> Rig:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "connected" if self.connected else "closed" if self._closing else "lost"
        return f"<Rig {self.port_name} {state}>"
