"""The real firmware as a device core: simavr runs the ELF, Python runs the paper's physics.

:class:`FirmwareDevice` has the interface of :class:`~sim_backend.device.core.VirtualDevice`
(``tick_s``, ``feed``, ``step``, ``drain``), so :class:`~sim_backend.transports.link.SimLink` and
every transport serve it unchanged. One :meth:`step` is one slice of ``tick_s`` (1 ms = 16000
cycles): the physics (the same :class:`~sim_backend.device.body.Body` as the virtual device: by
default the planar model driven by both wheels, with ``model=line`` the 1-D model and a fixed
axle for wheel 1) advances over the slice with the duty the H-bridges applied during the previous
slice, the encoder edges of that motion are
spread over the slice, and then the AVR runs exactly to the slice's end. Time is the AVR's cycle
count: a slow host only makes the run slower, never different.
"""

from __future__ import annotations

from collections import deque
from pathlib import Path

from eccbridge.errors import UsageError
from sim_backend.device import firmware as fw
from sim_backend.device.body import BodyModel, PlanarModel
from sim_backend.device.eeprom import SIZE as EEPROM_SIZE
from sim_backend.device.eeprom import Eeprom
from sim_backend.device.wiring import Wiring
from sim_backend.model.encoder import Encoder

from .harness import Avr

EM_AVR = 83
SETTINGS_BYTES = fw.SETTINGS_IMAGE_SIZE
"""The part of the EEPROM the firmware writes (its settings image), copied back every slice."""
EF_AVR_ARCH_AVR5 = 5  # the ATmega328P's architecture (the Mega 2560's is avr6)


def check_uno_elf(path: Path) -> None:
    """Refuse anything but an AVR ELF for the avr5 architecture (the Uno's ATmega328P).

    Arduino ELFs carry no ``.mmcu`` section, so the harness cannot tell a Mega build from an Uno
    build by itself; the ELF header's machine and architecture flags can.
    """
    head = path.read_bytes()[:52]
    if len(head) < 52 or head[:4] != b"\x7fELF" or head[4] != 1 or head[5] != 1:
        raise UsageError(f"not a 32-bit little-endian ELF file: {path}")
    machine = int.from_bytes(head[18:20], "little")
    flags = int.from_bytes(head[36:40], "little")
    if machine != EM_AVR or flags & 0x7F != EF_AVR_ARCH_AVR5:
        raise UsageError(
            f"{path}: not an ATmega328P (Uno, avr5) firmware; only the Uno runs in simavr here"
        )


class FirmwareDevice:
    """The sketch on an emulated Uno, its motors, encoders and body simulated in Python."""

    def __init__(
        self,
        elf: str | Path,
        model: BodyModel | None = None,
        *,
        tick_s: float = 1.0 / fw.CONTROL_RATE_HZ,
        wiring: Wiring | None = None,
        eeprom: Eeprom | None = None,
    ) -> None:
        path = Path(elf)
        if not path.is_file():
            raise UsageError(f"firmware ELF not found: {path}")
        check_uno_elf(path)
        self.avr = Avr(path)
        self.eeprom = eeprom or Eeprom()
        """The board's EEPROM (the settings): loaded into the AVR's, its changes copied back."""
        self.avr.eeprom_set(bytes(self.eeprom.data))
        self.model: BodyModel = model or PlanarModel()
        self.body = self.model.build()
        """The physics of the body and both wheels (:mod:`sim_backend.device.body`)."""
        self.encoder = Encoder(fw.ENCODER_CPR)
        self.wiring = wiring or Wiring()
        """Motors and encoders miswired on purpose (:mod:`sim_backend.device.wiring`)."""
        self._tick_s = tick_s
        self._slice = round(tick_s * self.avr.frequency)
        if self._slice <= 0:
            raise UsageError(f"tick_s too small: {tick_s}")
        self.motor_duty = (0.0, 0.0)
        """Mean signed duty of each H-bridge over the last slice (what the physics uses next)."""
        self.sync_edges: deque[tuple[float, bool]] = deque(maxlen=4096)
        """The sync LED pin's latest edges, oldest first: (device time in s, level after it)."""
        self.ticks = 0
        self._pending = b""

    @property
    def tick_s(self) -> float:
        """Device time per slice."""
        return self._tick_s

    @property
    def model_error(self) -> str | None:
        """Why the body's model stopped, or None while it runs."""
        return self.body.model_error

    @property
    def sync_led(self) -> bool:
        """The sync LED's pin (docs/protocol.md 3.1) now."""
        return self.avr.sync_led

    @property
    def counts(self) -> tuple[int, int]:
        """Encoder counts of the simulated wheels now (what the firmware has been shown)."""
        phi0, phi1 = self.body.wheel_angles
        return self.wiring.counts_seen((self.encoder.counts(phi0), self.encoder.counts(phi1)))

    def feed(self, data: bytes) -> None:
        """Bytes that reached the UART's pin; the harness clocks them in at the line rate."""
        self._pending += data
        self._push()

    def _push(self) -> None:
        if self._pending:
            n = self.avr.uart_push(self._pending)
            self._pending = self._pending[n:]

    def step(self) -> None:
        """Physics over the slice, its encoder edges, then the AVR to the slice's end."""
        d0, d1 = self.wiring.duties_applied(self.motor_duty)
        self.body.advance(self._tick_s, d0, d1)
        end = (self.ticks + 1) * self._slice
        c0, c1 = self.counts
        self.avr.encoder_target(0, c0, end)
        self.avr.encoder_target(1, c1, end)
        self._push()
        self.avr.run_until(end)
        self.motor_duty = self.avr.take_duty()
        hz = self.avr.frequency
        self.sync_edges.extend((cycle / hz, level) for cycle, level in self.avr.take_sync_edges())
        self.ticks += 1
        self.save_eeprom(SETTINGS_BYTES)

    def save_eeprom(self, n: int = EEPROM_SIZE) -> None:
        """Copy the AVR's first ``n`` EEPROM bytes back to :attr:`eeprom` (and its file) if the
        firmware wrote them: every slice for the settings, so the file has them by the time
        the firmware reports them stored."""
        data = self.avr.eeprom_get(n)
        if data != self.eeprom.data[:n]:
            self.eeprom.data[:n] = data
            self.eeprom.mark_changed()
            self.eeprom.save()

    def drain(self) -> bytes:
        """The bytes the UART sent since the last drain."""
        return self.avr.uart_pull()

    def close(self) -> None:
        """Keep the EEPROM, then free the emulated AVR."""
        if not self.avr.closed:
            self.save_eeprom()
        self.avr.close()
