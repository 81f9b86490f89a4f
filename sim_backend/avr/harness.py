"""ctypes binding of the simavr harness (``harness.c``): one :class:`Avr` per emulated board."""

from __future__ import annotations

import ctypes
import threading
from dataclasses import dataclass
from pathlib import Path

from eccbridge.errors import UsageError

from .build import library_path

N_VECTORS = 4
VECTOR_NAMES = ("INT0", "INT1", "PCINT2", "USART_RX")


class _Stats(ctypes.Structure):
    _fields_ = [
        ("tick_n", ctypes.c_uint64),
        ("tick_total", ctypes.c_uint64),
        ("tick_max", ctypes.c_uint64),
        ("isr_n", ctypes.c_uint64),
        ("isr_total", ctypes.c_uint64),
        ("isr_max", ctypes.c_uint64),
        ("isr_outside", ctypes.c_uint64),
        ("lat_n", ctypes.c_uint64 * N_VECTORS),
        ("lat_total", ctypes.c_uint64 * N_VECTORS),
        ("lat_max", ctypes.c_uint64 * N_VECTORS),
        ("edges", ctypes.c_uint64),
        ("rx_bytes", ctypes.c_uint64),
        ("tx_bytes", ctypes.c_uint64),
    ]


@dataclass(frozen=True, slots=True)
class CycleStats:
    """Cycle counts since :meth:`Avr.set_measure` (ticks need an ``ECCB_TICK_PIN`` build)."""

    tick_n: int
    tick_total: int
    tick_max: int
    isr_n: int
    isr_total: int
    isr_max: int
    isr_outside: int
    latency_n: tuple[int, ...]
    latency_total: tuple[int, ...]
    latency_max: tuple[int, ...]
    edges: int
    rx_bytes: int
    tx_bytes: int


_lib: ctypes.CDLL | None = None
_lib_lock = threading.Lock()


def _load() -> ctypes.CDLL:
    global _lib
    with _lib_lock:
        if _lib is None:
            lib = ctypes.CDLL(str(library_path()))
            vp, u64, i32, cp = ctypes.c_void_p, ctypes.c_uint64, ctypes.c_int, ctypes.c_char_p
            u8p = ctypes.POINTER(ctypes.c_uint8)
            lib.eh_open.restype = vp
            lib.eh_open.argtypes = [cp, cp, i32]
            lib.eh_close.argtypes = [vp]
            lib.eh_cycle.restype = u64
            lib.eh_cycle.argtypes = [vp]
            lib.eh_frequency.restype = ctypes.c_uint32
            lib.eh_frequency.argtypes = [vp]
            lib.eh_encoder_target.argtypes = [vp, i32, ctypes.c_int32, u64]
            lib.eh_uart_push.restype = i32
            lib.eh_uart_push.argtypes = [vp, cp, i32]
            lib.eh_uart_pull.restype = i32
            lib.eh_uart_pull.argtypes = [vp, u8p, i32]
            lib.eh_run_until.restype = i32
            lib.eh_run_until.argtypes = [vp, u64]
            lib.eh_take_duty.argtypes = [vp, ctypes.POINTER(ctypes.c_double)]
            lib.eh_outputs.argtypes = [vp, u8p]
            lib.eh_set_measure.argtypes = [vp, i32]
            lib.eh_get_stats.argtypes = [vp, ctypes.POINTER(_Stats)]
            lib.eh_stats_size.restype = i32
            lib.eh_sync_level.restype = i32
            lib.eh_sync_level.argtypes = [vp]
            lib.eh_sync_pull.restype = i32
            lib.eh_sync_pull.argtypes = [vp, ctypes.POINTER(u64), u8p, i32]
            lib.eh_eeprom_set.restype = i32
            lib.eh_eeprom_set.argtypes = [vp, cp, i32]
            lib.eh_eeprom_get.restype = i32
            lib.eh_eeprom_get.argtypes = [vp, u8p, i32]
            if lib.eh_stats_size() != ctypes.sizeof(_Stats):
                raise UsageError("the simavr harness library does not match its binding")
            _lib = lib
        return _lib


class Avr:
    """One emulated ATmega328P running a firmware ELF (not thread-safe; one owner)."""

    def __init__(self, elf: str | Path) -> None:
        self._lib = _load()
        err = ctypes.create_string_buffer(256)
        handle = self._lib.eh_open(str(elf).encode(), err, len(err))
        if not handle:
            raise UsageError(f"simavr: {err.value.decode(errors='replace')}")
        self._h: int | None = handle
        self._txbuf = (ctypes.c_uint8 * 8192)()
        self._duty = (ctypes.c_double * 2)()
        self._sync_cycles = (ctypes.c_uint64 * 64)()
        self._sync_levels = (ctypes.c_uint8 * 64)()
        self.frequency = int(self._lib.eh_frequency(handle))

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` freed the emulated AVR."""
        return self._h is None

    def _handle(self) -> int:
        if self._h is None:
            raise ValueError("the emulated AVR is closed")
        return self._h

    @property
    def cycle(self) -> int:
        """Cycles run since power-on."""
        return int(self._lib.eh_cycle(self._handle()))

    def encoder_target(self, wheel: int, count: int, until_cycle: int) -> None:
        """Spread the edges from the current count to ``count`` evenly up to ``until_cycle``."""
        self._lib.eh_encoder_target(self._handle(), wheel, count, until_cycle)

    def uart_push(self, data: bytes) -> int:
        """Queue bytes for the UART's receiver (injected one per byte time); how many fit."""
        return int(self._lib.eh_uart_push(self._handle(), data, len(data)))

    def uart_pull(self) -> bytes:
        """The bytes the UART has sent since the last call."""
        out = bytearray()
        while True:
            n = int(self._lib.eh_uart_pull(self._handle(), self._txbuf, len(self._txbuf)))
            out += bytes(self._txbuf[:n])
            if n < len(self._txbuf):
                return bytes(out)

    def run_until(self, cycle: int) -> None:
        """Run the AVR until its cycle counter reaches ``cycle``."""
        if self._lib.eh_run_until(self._handle(), cycle) != 0:
            raise UsageError(f"simavr: the AVR stopped (crashed or sleeping) at cycle {self.cycle}")

    def take_duty(self) -> tuple[float, float]:
        """Mean signed duty of both H-bridges since the last call."""
        self._lib.eh_take_duty(self._handle(), self._duty)
        return (float(self._duty[0]), float(self._duty[1]))

    def outputs(self) -> bytes:
        """PORTB, PORTD, TCCR0A, OCR0A, OCR0B now."""
        buf = (ctypes.c_uint8 * 5)()
        self._lib.eh_outputs(self._handle(), buf)
        return bytes(buf)

    @property
    def sync_led(self) -> bool:
        """The sync LED's pin (A0 = PC0) now."""
        return bool(self._lib.eh_sync_level(self._handle()))

    def take_sync_edges(self) -> list[tuple[int, bool]]:
        """The sync LED pin's changes since the last call: (cycle, level after it), in order."""
        out: list[tuple[int, bool]] = []
        cycles, levels = self._sync_cycles, self._sync_levels
        while True:
            n = int(self._lib.eh_sync_pull(self._handle(), cycles, levels, len(cycles)))
            out += [(int(cycles[i]), bool(levels[i])) for i in range(n)]
            if n < len(cycles):
                return out

    def eeprom_set(self, data: bytes) -> None:
        """Put ``data`` at the start of the EEPROM (before running: the sketch reads it at boot)."""
        if self._lib.eh_eeprom_set(self._handle(), data, len(data)) != 0:
            raise UsageError(f"simavr: cannot set {len(data)} bytes of EEPROM")
        if self.eeprom_get(len(data)) != data:
            raise UsageError("simavr: the EEPROM did not take the bytes it was given")

    def eeprom_get(self, n: int) -> bytes:
        """The EEPROM's first ``n`` bytes."""
        buf = (ctypes.c_uint8 * n)()
        if self._lib.eh_eeprom_get(self._handle(), buf, n) != 0:
            raise UsageError(f"simavr: cannot read {n} bytes of EEPROM")
        return bytes(buf)

    def set_measure(self, on: bool) -> None:
        """Start (or stop) the interrupt measurements; clears all statistics."""
        self._lib.eh_set_measure(self._handle(), 1 if on else 0)

    def stats(self) -> CycleStats:
        """The cycle statistics so far."""
        st = _Stats()
        self._lib.eh_get_stats(self._handle(), ctypes.byref(st))
        return CycleStats(
            st.tick_n, st.tick_total, st.tick_max,
            st.isr_n, st.isr_total, st.isr_max, st.isr_outside,
            tuple(st.lat_n), tuple(st.lat_total), tuple(st.lat_max),
            st.edges, st.rx_bytes, st.tx_bytes,
        )  # fmt: skip

    def close(self) -> None:
        """Free the emulated AVR."""
        if self._h is not None:
            self._lib.eh_close(self._h)
            self._h = None

    def __del__(self) -> None:
        self.close()
