"""The virtual device on the sketch's own C++: the firmware's logic built natively at first use.

:class:`NativeDevice` is :class:`~.core.VirtualDevice` with the firmware's logic not ported but
compiled: the sketch's plain-C++ files (``control``, ``profile``, ``motion``, ``report``,
``device``, ``commands``, ``sync``, ``settings`` and the codec, exactly those the firmware's unit
tests and the replay test compile) and ``native_board.cpp``, the sketch's ``loop()`` and the
virtual board around it (the receive interrupt's ESTOP, the receive and transmit rings, encoders
and motors with the settings' polarities, the sync LED, the EEPROM, ground truth),
built with g++ into a shared library in the cache of :mod:`sim_backend.native` (keyed on every
source and header) and driven through ctypes. With the planar model's engine in C
(:mod:`sim_backend.model.planar_native`) the engine is bound to the board, so that a batch of
ticks (:meth:`NativeDevice.run_ticks`) runs firmware and physics without coming back to Python;
other bodies (``model=line``, the planar model's Python engine) are advanced here between ticks.

The Python port (:mod:`.firmware`, :class:`~.core.VirtualDevice`) stays the reference: fed the
same bytes, the two send the same bytes and apply the same duties
(``tests/test_sim_device_native.py``). It is what runs without g++ or the sketch's sources, with
``ECCBRIDGE_DEVICE_NATIVE=0``, and for a traced device (``DeviceConfig.trace``);
:func:`virtual_device` chooses.
"""

from __future__ import annotations

import ctypes
import functools
import logging
import os
import shutil
import weakref
from collections import deque
from pathlib import Path
from typing import TYPE_CHECKING, Any

from eccbridge import protocol as p
from sim_backend.model import planar_native
from sim_backend.model.errors import ModelError
from sim_backend.model.planar_constants import PlanarMode
from sim_backend.native import NativeBuildError, build_library

from . import core
from . import firmware as fw
from .body import CONTACT_OF_PLANAR, BodyModel, PlanarBody, PlanarModel
from .core import GROUND_TRUTH_FRAME_BYTES, SYNC_EDGES_KEPT, DeviceConfig, VirtualDevice
from .eeprom import SIZE as EEPROM_BYTES
from .eeprom import Eeprom

if TYPE_CHECKING:
    from sim_backend.transports.link import Wire

log = logging.getLogger(__name__)

HERE = Path(__file__).parent
SKETCH = HERE.parents[1] / "firmware" / "arduino" / "eccbridge"
"""The sketch's sources (a checkout's; an installed package has none and runs the Python port)."""
LOGIC = (
    "control", "profile", "motion", "report", "device", "commands", "sync", "settings",
    "protocol", "protocol_messages",
)  # fmt: skip
"""The sketch's plain-C++ files: those the firmware's unit tests and the replay test compile."""
BOARD = HERE / "native_board.cpp"
HOOKS = HERE / "native_hooks.h"
CXXFLAGS = (
    "-O2", "-std=c++11", "-Wall", "-Wextra", "-Werror", "-fPIC", "-shared",
    "-ffp-contract=off",  # single precision as the AVR and the port compute it: no fused ops
)  # fmt: skip
RUNTIME_OPTIONS = (
    "-DECCB_BAUD=eccb_host_baud()",
    "-DECCB_BOARD_ID=eccb_host_board()",
    "-DECCB_CAPABILITIES=eccb_host_capabilities()",
    "-DECCB_TELEMETRY_CAP(ground_truth)=eccb_host_telemetry_cap(ground_truth)",
)
"""The sketch's compile-time identity, asked of the board at run time (native_hooks.h)."""

_D, _I32, _I64, _U32, _U64 = (
    ctypes.c_double, ctypes.c_int32, ctypes.c_int64, ctypes.c_uint32, ctypes.c_uint64
)  # fmt: skip
_PTR = ctypes.c_void_p
PIECES_CAP = 4096
EDGES_CAP = 4096


class VbConfig(ctypes.Structure):
    """``VbConfig`` of native_board.cpp: how the board is built."""

    _fields_ = [
        ("baud", _U32), ("capabilities", _U32), ("rx_drain_ticks", _U32), ("cpr", _I32),
        ("board", ctypes.c_uint16), ("max_tel_hz_gt", ctypes.c_uint16),
        ("tx_ring_bytes", ctypes.c_uint16), ("boot_cause", ctypes.c_uint16), ("measure", _I32),
    ]  # fmt: skip


class VbIo(ctypes.Structure):
    """``VbIo`` of native_board.cpp: what Python and the board share, field for field."""

    _fields_ = [
        ("phi", _D * 2), ("truth", _D * 11), ("truth_contact", _I32), ("backlog", _I32),
        ("line_mode", _I32), ("stop_on_output", _I32), ("tx_free_s", _D), ("byte_s", _D),
        ("tick_s", _D), ("link_tick", _I64), ("budget", _I64),
        ("motor_duty", _D * 2), ("ticks", _U64), ("rx_overflows", _U64),
        ("frames_received", _U64), ("out", _PTR), ("out_len", _U32), ("n_pieces", _U32),
        ("piece_tick", _PTR), ("piece_end", _PTR), ("engine_error", _I32),
        ("truth_wanted", _I32), ("truth_error", _I32), ("alert", _I32), ("estop_latched", _I32),
        ("sync_led", _I32), ("n_edges", _U32), ("edge_tick", _PTR), ("edge_level", _PTR),
        ("eeprom_written", _I32), ("eeprom_busy", _I32),
    ]  # fmt: skip


@functools.cache
def library() -> ctypes.CDLL | None:
    """The built library, or None when it cannot be had (the reason is logged once)."""
    sources = [SKETCH / f"{name}.cpp" for name in LOGIC]
    missing = [] if shutil.which("g++") else ["g++"]
    missing += [f"the sketch's {s}" for s in sources if not s.is_file()]
    command = [
        "g++", *CXXFLAGS, f"-I{SKETCH}", "-include", str(HOOKS), *RUNTIME_OPTIONS,
        "-o", "{out}", str(BOARD), *map(str, sources), "-lm",
    ]  # fmt: skip
    try:
        # every input named (the sketch's sources and headers, the hooks): no gcc -M at start-up
        inputs = [*sorted(SKETCH.glob("*.h")), *sources, HOOKS]
        path = build_library(
            BOARD, "eccbridge-device", command, "the native device", missing, inputs=inputs
        )
        lib = ctypes.CDLL(str(path))
    except (NativeBuildError, OSError) as exc:
        log.info("virtual device: running the Python port of the firmware (%s)", exc)
        return None
    lib.vb_io_size.restype = ctypes.c_size_t
    if lib.vb_io_size() != ctypes.sizeof(VbIo):
        log.warning("virtual device: the native board's layout differs; running the Python port")
        return None
    lib.vb_new.argtypes = [ctypes.POINTER(VbConfig)]
    lib.vb_new.restype = _PTR
    lib.vb_free.argtypes = [_PTR]
    lib.vb_free.restype = None
    lib.vb_io.argtypes = [_PTR]
    lib.vb_io.restype = _PTR
    lib.vb_bind_engine.argtypes = [_PTR, _PTR, _PTR, _PTR, _PTR, _PTR]
    lib.vb_bind_engine.restype = None
    lib.vb_boot.argtypes = [_PTR, _PTR]
    lib.vb_boot.restype = None
    lib.vb_fell_behind.argtypes = [_PTR]
    lib.vb_fell_behind.restype = None
    lib.vb_feed.argtypes = [_PTR, ctypes.c_char_p, ctypes.c_size_t]
    lib.vb_feed.restype = None
    lib.vb_run.argtypes = [_PTR, ctypes.c_int]
    lib.vb_run.restype = ctypes.c_int
    lib.vb_ticks_to_output.argtypes = [_PTR]
    lib.vb_ticks_to_output.restype = ctypes.c_int
    lib.vb_wheel_mode.argtypes = [_PTR, ctypes.c_int]
    lib.vb_wheel_mode.restype = ctypes.c_int
    lib.vb_duty_out.argtypes = [_PTR, ctypes.c_int]
    lib.vb_duty_out.restype = ctypes.c_float
    return lib


def native_wanted() -> bool:
    """Whether the native device is asked for (``ECCBRIDGE_DEVICE_NATIVE`` is not ``0``)."""
    return os.environ.get("ECCBRIDGE_DEVICE_NATIVE", "1") != "0"


def virtual_device(
    model: BodyModel | None = None,
    config: DeviceConfig | None = None,
    native: bool = True,
    eeprom: Eeprom | None = None,
) -> VirtualDevice | NativeDevice:
    """A virtual device on ``eeprom``: the native one where it builds and ``native`` asks for it,
    else (or traced, or miswired on purpose: :mod:`.wiring` lives in the Python port) the
    Python port."""
    cfg = config or DeviceConfig()
    lib = library() if native and not cfg.trace and cfg.wiring.correct else None
    if lib is None:
        return VirtualDevice(model, cfg, eeprom)
    return NativeDevice(model, cfg, lib, eeprom)


class NativeDevice:
    """The interface of :class:`~.core.VirtualDevice` (feed, step, drain), and batches of ticks.

    The board's state lives in the library; :attr:`body` is the same physics as the Python
    port's, bound to the board when it is the planar model's C engine.
    """

    trace: None = None
    """Never traced (a traced device is the Python port's)."""

    def __init__(
        self,
        model: BodyModel | None,
        config: DeviceConfig,
        lib: ctypes.CDLL,
        eeprom: Eeprom | None = None,
    ) -> None:
        self.model: BodyModel = model or PlanarModel()
        self.config = config
        self.eeprom = eeprom or Eeprom()
        """The board's EEPROM (:mod:`.eeprom`): the board writes its bytes in place."""
        self.eeprom.power_on()
        self._eeprom_bytes = (ctypes.c_uint8 * EEPROM_BYTES).from_buffer(self.eeprom.data)
        self._eeprom_unsaved = False
        self.sync_edges: deque[tuple[float, bool]] = deque(maxlen=SYNC_EDGES_KEPT)
        """The sync LED's latest edges, oldest first: (device time in s, level after the edge)."""
        self.control_rate_hz = fw.CONTROL_RATE_HZ
        self._dt = 1.0 / self.control_rate_hz
        self.body = self.model.build()
        """The physics of the body and both wheels (:mod:`.body`)."""
        self.tx_backlog: Any = lambda: 0
        """Bytes written earlier and still in the transmit ring (the link sets this)."""
        self._lib = lib
        both = fw.TELEMETRY_WIRE_BYTES + GROUND_TRUTH_FRAME_BYTES
        cfg = VbConfig(
            baud=config.baud,
            capabilities=int(core.CAPABILITIES),  # read now, as VirtualDevice does
            rx_drain_ticks=(
                max(1, round(config.rx_drain_ms / 1000.0 * self.control_rate_hz))
                if config.rx_drain_ms > 0
                else 0
            ),
            cpr=fw.ENCODER_CPR,
            board=int(p.Board.VIRTUAL),
            max_tel_hz_gt=min(fw.max_telemetry_hz(config.baud), config.baud * 8 // (100 * both)),
            tx_ring_bytes=config.tx_ring_bytes,
            boot_cause=config.boot_cause,
            measure=int(config.measure_loop),
        )
        board = lib.vb_new(ctypes.byref(cfg))
        self._board = board
        self._finalizer = weakref.finalize(self, lib.vb_free, board)
        self._io = io = VbIo.from_address(lib.vb_io(board))
        self._run = lib.vb_run
        self._run_args: tuple[float, float, bool] | None = None
        self._piece_tick = (_I64 * PIECES_CAP).from_address(io.piece_tick)
        self._piece_end = (_U32 * PIECES_CAP).from_address(io.piece_end)
        self._engine = self._bind(self.body)
        if self._engine is None:
            io.phi[0], io.phi[1] = self.body.wheel_angles
        self._edge_tick = (_I64 * EDGES_CAP).from_address(io.edge_tick)
        self._edge_level = (ctypes.c_uint8 * EDGES_CAP).from_address(io.edge_level)
        lib.vb_boot(board, ctypes.addressof(self._eeprom_bytes))

    def _bind(self, body: object) -> planar_native.NativeEngine | None:
        """Bind the planar model's C engine to the board (None: a body Python advances)."""
        if not isinstance(body, PlanarBody):
            return None
        engine = body.rig.engine
        if not isinstance(engine, planar_native.NativeEngine):
            return None
        run = planar_native.RunStruct
        offsets = (ctypes.c_size_t * 5)(
            run.req_duty1.offset, run.req_duty2.offset, run.req_budget.offset, run.y.offset,
            run.mode.offset,
        )  # fmt: skip
        contact = (_I32 * 3)(*(CONTACT_OF_PLANAR[PlanarMode(code)] for code in range(3)))
        self._lib.vb_bind_engine(
            self._board,
            ctypes.cast(engine.lib.planar_advance, _PTR),
            ctypes.cast(engine.lib.planar_contact_forces, _PTR),
            engine.addr,
            offsets,
            contact,
        )
        self._io.budget = body.step_budget
        return engine

    # ------------------------------------------------------------------ the core API

    @property
    def tick_s(self) -> float:
        """Device time per control tick."""
        return self._dt

    @property
    def ticks(self) -> int:
        """Control ticks since boot."""
        return int(self._io.ticks)

    @property
    def t_us(self) -> int:
        """Device time of the current tick in microseconds (wrapping u32, as micros())."""
        return (self.ticks * fw.CONTROL_PERIOD_US) & 0xFFFFFFFF

    @property
    def model_error(self) -> str | None:
        """Why the body's model stopped, or None while it runs."""
        return self.body.model_error

    @property
    def motor_duty(self) -> tuple[float, float]:
        """What the H-bridges apply: the PWM-quantised duties, 0 while the ESTOP is latched."""
        d = self._io.motor_duty
        return d[0], d[1]

    @property
    def rx_overflows(self) -> int:
        """Bytes lost to a full receive ring."""
        return int(self._io.rx_overflows)

    @property
    def frames_received(self) -> int:
        """Valid frames the main loop handled."""
        return int(self._io.frames_received)

    @property
    def tx_ring_bytes(self) -> int:
        """The transmit ring's size."""
        return self.config.tx_ring_bytes

    @property
    def sync_led(self) -> bool:
        """The sync LED (docs/protocol.md 3.1) now: its level since the start of the last tick."""
        return bool(self._io.sync_led)

    @property
    def estop_latched(self) -> bool:
        """Whether the emergency stop is latched."""
        return bool(self._io.estop_latched)

    def wheel_mode(self, wheel: int) -> int:
        """A wheel's mode (``TELEMETRY.mode``: idle, duty, speed, profile)."""
        return int(self._lib.vb_wheel_mode(self._board, wheel))

    def feed(self, data: bytes) -> None:
        """Bytes arriving at the UART now (between two control ticks)."""
        if data:
            self._io.backlog = self.tx_backlog()
            self._lib.vb_feed(self._board, data, len(data))

    def step(self) -> None:
        """One control tick of ``loop()``, then the physics over the tick; output to drain."""
        io = self._io
        self._run_args = None
        io.line_mode = 0
        io.backlog = self.tx_backlog()
        io.stop_on_output = 1
        self._ticks(1)
        io.n_pieces = 0

    def drain(self) -> bytes:
        """The bytes sent since the last drain."""
        io = self._io
        if not io.out_len:
            return b""
        out = ctypes.string_at(io.out, io.out_len)
        io.out_len = 0
        io.n_pieces = 0
        return out

    def run_ticks(
        self, n: int, link_tick: int, tick_s: float, line: Wire, stop_on_output: bool
    ) -> tuple[int, list[tuple[int, bytes]]]:
        """Up to ``n`` ticks, the first at the link's tick ``link_tick``, with the line to the host.

        Returns the ticks run and the output per tick that sent anything, ``(the link's tick,
        bytes)``, for the caller to put on ``line`` at that tick, every byte (a lossy line asks
        ``stop_on_output``: the batch then ends at the first tick that sent something, as it
        does after a tick whose physics stopped).
        """
        io = self._io
        io.link_tick = link_tick
        io.tx_free_s = line.tx_free_s
        args = (tick_s, line.byte_s, stop_on_output)
        if args != self._run_args:  # seldom changes: a foreign struct's fields cost to write
            self._run_args = args
            io.line_mode = 1
            io.tick_s, io.byte_s, io.stop_on_output = args
        ran = self._ticks(n)
        pieces: list[tuple[int, bytes]] = []
        count = io.n_pieces
        if count:
            out = ctypes.string_at(io.out, io.out_len)
            start = 0
            for tick, end in zip(self._piece_tick[:count], self._piece_end[:count], strict=True):
                pieces.append((tick, out[start:end]))
                start = end
            io.n_pieces = 0
            io.out_len = 0
        return ran, pieces

    def _ticks(self, n: int) -> int:
        io = self._io
        engine = self._engine
        if engine is not None:
            ran: int = self._run(self._board, n)
            if io.alert:
                self._alerted()
            if self._eeprom_unsaved and not io.eeprom_busy:
                self._eeprom_saved()
            return ran
        body, run, board, dt = self.body, self._run, self._board, self._dt
        pieces = io.n_pieces
        ran = 0
        while ran < n:
            if io.truth_wanted:
                g = body.truth()
                io.truth[:] = g[:11]
                io.truth_contact = g.contact
            run(board, 1)
            d = io.motor_duty
            body.advance(dt, d[0], d[1])
            io.phi[0], io.phi[1] = body.wheel_angles
            ran += 1
            if (io.stop_on_output and io.n_pieces != pieces) or io.n_pieces >= PIECES_CAP - 1:
                break
        if io.alert:
            self._alerted()
        if self._eeprom_unsaved and not io.eeprom_busy:
            self._eeprom_saved()
        return ran

    def _alerted(self) -> None:
        """What the board flagged in the last ticks: sync edges, EEPROM writes, the engine."""
        io = self._io
        io.alert = 0
        if io.n_edges:
            dt, ticks, levels = self._dt, self._edge_tick, self._edge_level
            self.sync_edges.extend((ticks[i] * dt, bool(levels[i])) for i in range(io.n_edges))
            io.n_edges = 0
        if io.eeprom_written:
            self.eeprom.writes += io.eeprom_written
            self.eeprom.mark_changed()
            self._eeprom_unsaved = True
            io.eeprom_written = 0
        engine = self._engine
        if engine is not None:
            if io.engine_error and self.body.model_error is None:
                self.body.stop(planar_native.error_message(engine.run))
            if io.truth_error:
                raise ModelError(planar_native.error_message(engine.run))

    def _eeprom_saved(self) -> None:
        """The write has finished: the EEPROM's file is brought up to date, as Eeprom.tick does."""
        self._eeprom_unsaved = False
        self.eeprom.save()

    def ticks_to_output(self) -> int | None:
        """Ticks from the next one until one that sends something, as far as the firmware
        knows (its next telemetry frame, an event waiting for room, its host watchdog's trip);
        None if it plans nothing. Events of a profile are not foreseen."""
        k = int(self._lib.vb_ticks_to_output(self._board))
        return None if k < 0 else k

    def fell_behind(self, seconds: float) -> None:
        """A real-time transport skipped ``seconds``: an overrun, as on the board (core.py)."""
        if seconds > 0.0:
            self._lib.vb_fell_behind(self._board)
