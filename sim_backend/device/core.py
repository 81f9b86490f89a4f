"""The virtual device: the firmware's main loop around the paper's physics, bytes in and bytes out.

:class:`VirtualDevice` is what the Arduino would be if its motors, encoders and body were the
model of :mod:`sim_backend.model`: it speaks ``docs/protocol.md`` through :mod:`eccbridge.protocol`,
runs the firmware's control tick (:mod:`.firmware`: speed estimate, PID, profiles) every 1 ms of
device time, and reports only what the firmware could see (encoder counts quantised from the
wheel angles, speeds estimated from them), plus the simulated-only ``GROUND_TRUTH`` when asked.

It is a pure core: :meth:`feed` (bytes arriving at the UART), :meth:`step` (one control tick),
:meth:`drain` (bytes the UART would send). No threads, no clocks, no I/O, so that every transport
(lockstep URL, real-time pseudo-terminal, TCP) wraps the same object and a test can drive it tick
by tick.

The physics is a :class:`~.body.Body` (:mod:`.body`): by default the planar model, in which
wheel 0 (the longitudinal eccentric) and wheel 1 (the transversal one) both drive the body; with
``model=line`` the paper's 1-D model for wheel 0 and a fixed axle for wheel 1.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from eccbridge import protocol as p
from sim_backend.model.encoder import TAU, Encoder

from . import firmware as fw
from .body import BodyModel, PlanarModel
from .eeprom import Eeprom
from .firmware.encoders import Encoders
from .firmware.motors import motor_duty
from .firmware.storage import storage_read, storage_service
from .wiring import Wiring

MCUSR_PORF = 0x01
MCUSR_EXTRF = 0x02

CAPABILITIES = (
    p.Capability.CLOSED_LOOP_SPEED
    | p.Capability.TIME_PROFILES
    | p.Capability.ANGLE_PROFILES
    | p.Capability.GROUND_TRUTH
    | p.Capability.RT_ESTOP
    | p.Capability.SYNC_OUTPUT
    | p.Capability.SETTINGS
)
"""What the virtual board offers: everything but the hardware watchdog (it has no MCU)."""

GROUND_TRUTH_FRAME_BYTES = 60
SYNC_EDGES_KEPT = 4096
"""How many of the sync LED's latest edges :attr:`VirtualDevice.sync_edges` keeps (8 minutes)."""


@dataclass(frozen=True, slots=True)
class DeviceConfig:
    """How this virtual board is built and wired.

    ``baud`` is what the firmware was built for (it sets ``max_telemetry_hz``); ``rx_drain_ms`` > 0
    stalls the main loop so that the 64-byte receive buffer is emptied only that often (the
    overflow fault); ``measure_loop`` reports the Python time of each tick as ``loop_max_us``
    (real-time transports; off in lockstep so that runs are bit-for-bit repeatable);
    ``wiring`` miswires the motors and encoders on purpose (:mod:`.wiring`, for
    ``eccbridge check``); ``boot_cause`` is the MCUSR value reported by ``EVENT(BOOT)``;
    ``trace`` records every call into the firmware logic with its inputs and outputs
    (:attr:`VirtualDevice.trace`), which is how the tests replay a session through the C++
    firmware and compare.
    """

    baud: int = fw.BAUD
    rx_drain_ms: float = 0.0
    measure_loop: bool = False
    boot_cause: int = MCUSR_PORF
    tx_ring_bytes: int = fw.TX_RING_BYTES
    trace: bool = False
    wiring: Wiring = field(default_factory=Wiring)


class VirtualDevice:
    """The sketch's ``loop()`` and the board's hardware around :class:`.firmware.Device`.

    The hardware is modelled here: the encoders (counts quantised from the model's wheel angles),
    the motors (``motors_apply``: 8-bit PWM of the tick's duty, off while the ESTOP is latched,
    then the model's motor law from duty to torque), and the UART (the receive interrupt's ESTOP
    shadow, the 64-byte receive ring, the 95-byte transmit ring whose free space decides whether
    telemetry goes out). The firmware's logic is :mod:`.firmware`, a port of the C++.
    """

    def __init__(
        self,
        model: BodyModel | None = None,
        config: DeviceConfig | None = None,
        eeprom: Eeprom | None = None,
    ) -> None:
        self.model: BodyModel = model or PlanarModel()
        self.config = config or DeviceConfig()
        cfg = self.config
        self.eeprom = eeprom or Eeprom()
        """The board's EEPROM, the settings' home (:mod:`.eeprom`; outlives a reset if shared)."""
        self.eeprom.power_on()
        self.control_rate_hz = fw.CONTROL_RATE_HZ
        self._dt = 1.0 / self.control_rate_hz
        self.encoder = Encoder(fw.ENCODER_CPR)
        self._link_stats = fw.LinkStats(0, 0)
        self._duty_in: tuple[float, float, tuple[bool, bool]] = (0.0, 0.0, (False, False))
        self._duty_out = (0.0, 0.0)
        self.body = self.model.build()
        """The physics of the body and both wheels (:mod:`.body`)."""
        self._miswired = None if cfg.wiring.correct else cfg.wiring
        """The injected wiring faults, None for a correctly wired rig (the every-tick fast path)."""
        self.motor_duty = (0.0, 0.0)
        """What the H-bridges apply: the PWM-quantised duties, 0 while the ESTOP is latched."""
        self.sync_led = False
        """The sync LED (docs/protocol.md 3.1) now: its level since the start of the last tick."""
        self.sync_edges: deque[tuple[float, bool]] = deque(maxlen=SYNC_EDGES_KEPT)
        """The sync LED's latest edges, oldest first: (device time in s, level after the edge)."""

        self.ticks = 0
        self._tx = bytearray()
        self.tx_backlog: Callable[[], int] = lambda: 0
        """Bytes written earlier and still in the transmit ring (the link sets this)."""
        self.tx_ring_bytes = cfg.tx_ring_bytes
        self._measure_loop = cfg.measure_loop
        self._decoder = p.StreamDecoder()
        self._unknown_seen = 0
        self._isr_tail = b""
        self._rx_buf = bytearray()
        self._rx_drain_ticks = (
            max(1, round(cfg.rx_drain_ms / 1000.0 * self.control_rate_hz))
            if cfg.rx_drain_ms > 0
            else 0
        )
        self.rx_overflows = 0
        self.frames_received = 0
        self.trace: list[tuple[object, ...]] | None = [] if cfg.trace else None
        """With ``DeviceConfig.trace``: one entry per call into the firmware logic, ``(op,
        inputs..., tx-space values it read, bytes it wrote)``; ops ``B`` boot (with the EEPROM's
        settings image), ``R`` received bytes, ``E`` the interrupt's ESTOP, ``T`` tick (with both
        duties' float bits), ``S`` the loop's ESTOP service, EEPROM step (whether the EEPROM was
        ready; the byte written, address and value, -1 for none) and event flush."""
        self._op_space: list[int] = []
        self._op_out = bytearray()

        # setup(): encoders read (no polarity yet), the EEPROM read, device_init, EVENT(BOOT).
        self._encoders = Encoders(self._encoder_counts())
        self._polarity_known = False
        image = storage_read(self.eeprom)
        self.fw = fw.Device(
            self,
            self._read_raw(),
            cfg.boot_cause,
            image,
            baud=cfg.baud,
            board=int(p.Board.VIRTUAL),
            capabilities=int(CAPABILITIES),
        )
        self._polarity_known = True
        both = fw.TELEMETRY_WIRE_BYTES + GROUND_TRUTH_FRAME_BYTES
        self.fw.max_telemetry_hz_gt = min(self.fw.max_telemetry_hz, cfg.baud * 8 // (100 * both))
        self.fw.on_telemetry = self._after_telemetry
        raw = self._read_raw()
        self.fw.boot_event(0)
        self.fw.out.flush_events()
        self._traced("B", raw[0], raw[1], cfg.boot_cause, image)

    # ------------------------------------------------------------------ the core API

    @property
    def tick_s(self) -> float:
        """Device time per control tick."""
        return self._dt

    @property
    def model_error(self) -> str | None:
        """Why the body's model stopped, or None while it runs."""
        return self.body.model_error

    @property
    def t_us(self) -> int:
        """Device time of the current tick in microseconds (wrapping u32, as micros())."""
        return (self.ticks * fw.CONTROL_PERIOD_US) & 0xFFFFFFFF

    def feed(self, data: bytes) -> None:
        """Bytes arriving at the UART now (between two control ticks)."""
        if not data:
            return
        if self._rx_drain_ticks == 0:
            # The main loop keeps up with the line (it handles a frame per pass, many passes per
            # byte time), so the interrupt's ESTOP shadow and the parser alternate frame by frame.
            start = 0
            while start < len(data):
                end = data.find(0, start)
                end = len(data) if end < 0 else end + 1
                piece = data[start:end]
                self._isr_scan(piece)
                self._parse(piece)
                start = end
            return
        self._isr_scan(data)
        room = max(0, fw.RX_RING_BYTES - len(self._rx_buf))
        if len(data) > room:
            self.rx_overflows += len(data) - room
            data = data[:room]
        self._rx_buf += data

    def step(self) -> None:
        """One control tick of ``loop()``, then the physics over the tick."""
        dev = self.fw
        measure = self._measure_loop
        t0 = time.perf_counter_ns() if measure else 0
        t_us = self.t_us
        link = self._link_stats
        dropped, overflows = self._decoder.stats.dropped & 0xFFFF, self.rx_overflows & 0xFFFF
        if link.rx_errors != dropped or link.rx_overflows != overflows:
            link = self._link_stats = fw.LinkStats(dropped, overflows)
        raw = self._read_raw()
        self._write_sync_led()
        dev.tick(t_us, raw, link)
        if self.trace is not None:
            w = dev.motion.w
            self._traced(
                "T", t_us, raw[0], raw[1], link.rx_errors, link.rx_overflows,
                fw.bits(w[0].duty_out), fw.bits(w[1].duty_out),
            )  # fmt: skip
        self._motors_apply()
        if measure:
            dev.sched.finish((time.perf_counter_ns() - t0) // 1000)
        if self._rx_drain_ticks and self.ticks % self._rx_drain_ticks == 0 and self._rx_buf:
            data = bytes(self._rx_buf)  # a stalled main loop finally reads its receive ring
            self._rx_buf.clear()
            self._parse(data)
        dev.service_estop(t_us)
        ready = self.eeprom.ready()
        written = storage_service(dev, self.eeprom, t_us)
        self.eeprom.tick()
        if dev.out.events.ev:
            dev.out.flush_events()
        if self.trace is not None:
            self._traced("S", t_us, int(ready), *(written or (-1, -1)))
        d0, d1 = self.motor_duty  # the physics: the applied duties held over the tick
        if self._miswired is not None:
            d0, d1 = self._miswired.duties_applied((d0, d1))
        self.body.advance(self._dt, d0, d1)
        self.ticks += 1

    def drain(self) -> bytes:
        """The bytes sent since the last drain."""
        if not self._tx:
            return b""
        out = bytes(self._tx)
        self._tx.clear()
        return out

    @property
    def estop_latched(self) -> bool:
        """Whether the emergency stop is latched."""
        return self.fw.estop.latched

    def wheel_mode(self, wheel: int) -> int:
        """A wheel's mode (``TELEMETRY.mode``: idle, duty, speed, profile)."""
        return self.fw.motion.w[wheel].mode

    def ticks_to_output(self) -> int | None:
        """Ticks from the next one until one that sends something, as far as the firmware
        knows (its next telemetry frame, an event waiting for room, its host watchdog's trip);
        None if it plans nothing. Events of a profile are not foreseen."""
        dev = self.fw
        if dev.out.events.ev:
            return 0
        k = dev.tel_countdown - 1 if dev.tel_n else None
        wd = dev.host_wd
        if wd.armed and not wd.tripped:
            left = wd.timeout_us - ((self.t_us - wd.last_us) & 0xFFFF_FFFF)
            w = max(0, -(-left // fw.CONTROL_PERIOD_US))
            k = w if k is None else min(k, w)
        return k

    def fell_behind(self, seconds: float) -> None:
        """A real-time transport could not run the ticks on time and skipped ``seconds``.

        On the board a tick that starts a period late counts an overrun (``CONTROL_OVERRUN`` in
        the next telemetry frame, ``overruns`` counted); so does this one, so that a host sees
        from the device that it falls behind real time.
        """
        if seconds > 0.0:
            sched = self.fw.sched
            sched.overruns = (sched.overruns + 1) & 0xFFFF
            sched.overran = True

    # ------------------------------------------------------------------ TxPort (the UART ring)

    def space(self) -> int:
        """``serial_tx_space``: free bytes in the transmit ring."""
        free = self.tx_ring_bytes - self.tx_backlog() - len(self._tx)
        if self.trace is not None:
            self._op_space.append(free)
        return free

    def write(self, frame: bytes) -> None:
        """``serial_write`` (on the board it waits for room; here it never blocks)."""
        self._tx += frame
        if self.trace is not None:
            self._op_out += frame

    def _traced(self, op: str, *inputs: object) -> None:
        """Close one traced call: its inputs, the tx-space values it read, the bytes it wrote."""
        if self.trace is not None:
            self.trace.append((op, *inputs, tuple(self._op_space), bytes(self._op_out)))
            self._op_space = []
            self._op_out = bytearray()

    # ------------------------------------------------------------------ receive path

    def _isr_scan(self, data: bytes) -> None:
        """The UART receive interrupt: an ESTOP frame cuts the motors at its delimiter.

        It sees every byte, including those a full receive ring then loses, which is why the
        emergency stop works even when the main loop is stalled.
        """
        if 0 not in data:
            self._isr_tail = (self._isr_tail + data)[-(p.MAX_ENCODED + 1) :]
            return
        parts = (self._isr_tail + data).split(b"\0")
        self._isr_tail = parts.pop()[-(p.MAX_ENCODED + 1) :]
        for seg in parts:
            # The shadow holds 7 bytes: an ESTOP frame is 6 raw bytes, 7 COBS bytes.
            if len(seg) == 7 and _is_estop_frame(seg):
                self.fw.estop.trigger()
                self.motor_duty = (0.0, 0.0)  # motors_kill_from_isr
                self._traced("E")

    def _parse(self, data: bytes) -> None:
        """The main loop's pass over received bytes: frames to ``commands_handle``."""
        dev = self.fw
        frames = self._decoder.feed(data)
        unknown = self._decoder.stats.unknown_type
        if unknown != self._unknown_seen:
            # CRC-correct frames of an unknown type still feed the host watchdog (the sketch).
            self._unknown_seen = unknown
            dev.host_wd.feed(self.t_us)
        raw = self._read_raw() if frames or self.trace is not None else (0, 0)
        for frame in frames:
            self.frames_received += 1
            dev.handle(frame, self.t_us, raw)
            dev.service_estop(self.t_us)
            dev.out.flush_events()
        self._traced("R", self.t_us, raw[0], raw[1], bytes(data))

    # ------------------------------------------------------------------ hardware models

    def _encoder_counts(self) -> tuple[int, int]:
        """The encoders' counts of the true wheel angles (what the interrupt decoder holds).

        :meth:`Encoder.counts` inlined, in its order of operations (it runs every tick):
        ``floor(phi / 2pi * cpr)``.
        """
        phi0, phi1 = self.body.wheel_angles
        cpr = fw.ENCODER_CPR
        c0, c1 = math.floor(phi0 / TAU * cpr), math.floor(phi1 / TAU * cpr)
        if self._miswired is not None:
            return self._miswired.counts_seen((c0, c1))
        return c0, c1

    def _read_raw(self) -> tuple[int, int]:
        """``encoders_read``: the raw counts, with the settings' polarity once the device has
        read its settings (setup() reads the encoders once before)."""
        reverse = self.fw.enc_reverse if self._polarity_known else (False, False)
        return self._encoders.read(self._encoder_counts(), reverse)

    def _write_sync_led(self) -> None:
        """The sketch's first act in a tick: the sync output's level to its pin (an LED)."""
        level = bool(self.fw.sync.out)
        if level != self.sync_led:
            self.sync_led = level
            self.sync_edges.append((self.ticks * self._dt, level))

    def _motors_apply(self) -> None:
        """``motors_apply``: the 8-bit PWM of each duty with its sign (flipped for a reversed
        motor); all off while latched."""
        if self.fw.estop.latched:
            self.motor_duty = (0.0, 0.0)
            return
        w = self.fw.motion.w
        d0, d1 = w[0].duty_out, w[1].duty_out
        rev = self.fw.motor_reverse
        if (d0, d1, rev) != self._duty_in:  # the PWM of an unchanged duty is unchanged
            self._duty_in = (d0, d1, rev)
            self._duty_out = (motor_duty(d0, rev[0]), motor_duty(d1, rev[1]))
        self.motor_duty = self._duty_out

    def _after_telemetry(self, t_us: int) -> None:
        """Simulator only: GROUND_TRUTH after each telemetry frame, when asked.

        It does not ask the ring for room (telemetry and ground truth, 116 bytes, never fit the
        board's 95 at once); the lower rate cap with ground truth (80 % of the line for both
        frames) leaves the line idle again before the next telemetry tick, so the firmware's own
        decisions about room are the same as without it.
        """
        if self.fw.ground_truth:
            self.fw.out.send(self._ground_truth(t_us))

    def _ground_truth(self, t_us: int) -> p.GroundTruth:
        g = self.body.truth()
        f32 = fw.f32
        return p.GroundTruth(
            t_us, f32(g.x_m), f32(g.y_m), f32(g.theta_rad), f32(g.vx_m_s), f32(g.vy_m_s),
            f32(g.wz_rad_s), f32(g.normal_n), f32(g.friction_x_n), f32(g.friction_y_n),
            f32(g.phi0_rad), f32(g.phi1_rad), g.contact, self.fw.sync.pin, 0,
        )  # fmt: skip


_ESTOP_TYPE = int(p.MsgType.ESTOP)


def _is_estop_frame(seg: bytes) -> bool:
    """``proto_is_estop_frame``: whether the COBS bytes of one frame are a valid ESTOP frame.

    The raw frame's first byte is its type, which COBS leaves at ``seg[1]`` unless the first
    code byte is 1 (a zero type): anything else, a HEARTBEAT of the same length for one, is
    passed over without decoding.
    """
    if seg[0] < 2 or seg[1] != _ESTOP_TYPE:
        return False
    try:
        frame = p.decode(seg)
    except p.FrameError:
        return False
    return frame.type == p.MsgType.ESTOP
