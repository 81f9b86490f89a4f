"""Message types of the wire protocol v2: one typed class per message of ``docs/protocol.md`` §4.

Each message is a :class:`typing.NamedTuple` whose fields carry their wire type in an
``Annotated`` tag (``U8``, ``F32``, ...). That one declaration is the single source of the payload
layout: :data:`MESSAGES` derives the ``struct`` format and the size from it, and
:mod:`eccbridge.protocol.schema` derives the canonical schema text (and so the schema hash).
NamedTuples keep decoding cheap: a payload becomes a message with one ``unpack_from`` and one
``_make``, which is what lets the stream decoder reach its frames-per-second goal.

Field values are plain ``int``/``float``; the enums below are ``IntEnum``/``IntFlag`` so that they
compare equal to those ints and can be passed where an int is expected. A decoder never turns a
received value into an enum, because a value this version does not name must not make it raise.

``PROFILE_DATA.points`` is a tuple of exactly 6 ``(x, y)`` tuples (unused slots are ``(0.0, 0.0)``);
:func:`profile_data` builds one from fewer points.
"""

from __future__ import annotations

import builtins
import functools
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import IntEnum, IntFlag
from typing import Annotated, Any, NamedTuple, get_type_hints

# Wire-type tags of the spec; the second element of each Annotated is the spec's type name.
U8 = Annotated[int, "u8"]
I8 = Annotated[int, "i8"]
U16 = Annotated[int, "u16"]
I16 = Annotated[int, "i16"]
U32 = Annotated[int, "u32"]
I32 = Annotated[int, "i32"]
F32 = Annotated[float, "f32"]

Point = tuple[float, float]
Points = tuple[Point, Point, Point, Point, Point, Point]
PROFILE_DATA_POINTS = 6


@dataclass(frozen=True)
class Record:
    """A fixed group of scalar fields repeated in an :class:`Array` (C: a struct ``cname``)."""

    cname: str
    fields: tuple[tuple[str, str], ...]

    @property
    def spelling(self) -> str:
        """Schema spelling of one element, e.g. ``(x:f32,y:f32)``."""
        return "(" + ",".join(f"{name}:{ftype}" for name, ftype in self.fields) + ")"

    @property
    def size(self) -> int:
        """Bytes of one element."""
        return sum(SCALAR_SIZES[ftype] for _, ftype in self.fields)


@dataclass(frozen=True)
class Array:
    """A payload field of ``n`` elements: a scalar type or a :class:`Record` (spec §3 spelling).

    In Python an array of ``u8`` is ``bytes`` (zero-padded to ``n`` on the wire), an array of
    records a tuple of ``n`` tuples.
    """

    element: str | Record
    n: int

    @property
    def spelling(self) -> str:
        """Schema spelling, e.g. ``u8[12]`` or ``(x:f32,y:f32)[6]``."""
        element = self.element if isinstance(self.element, str) else self.element.spelling
        return f"{element}[{self.n}]"

    @property
    def element_size(self) -> int:
        """Bytes of one element."""
        return SCALAR_SIZES[self.element] if isinstance(self.element, str) else self.element.size

    @property
    def size(self) -> int:
        """Bytes of the whole array."""
        return self.n * self.element_size


POINT = Record("ProtoPoint", (("x", "f32"), ("y", "f32")))
"""One profile point (x, y) of ``PROFILE_DATA``."""
POINTS = Array(POINT, PROFILE_DATA_POINTS)
POINTS_FTYPE = POINTS.spelling
"""Schema spelling of ``PROFILE_DATA.points`` (spec §3)."""

SCALAR_SIZES: dict[str, int] = {"u8": 1, "i8": 1, "u16": 2, "i16": 2, "u32": 4, "i32": 4, "f32": 4}
STRUCT_CODES: dict[str, str] = {
    "u8": "B",
    "i8": "b",
    "u16": "H",
    "i16": "h",
    "u32": "I",
    "i32": "i",
    "f32": "f",
}


class MsgType(IntEnum):
    """Header ``type`` byte: 0x01-0x3F host to device, 0x40-0x6F device to host, 0x70-0x7F sim."""

    HELLO = 0x01
    HEARTBEAT = 0x02
    SET_DUTY = 0x03
    SET_SPEED = 0x04
    STOP = 0x05
    ESTOP = 0x06
    CLEAR_ESTOP = 0x07
    SET_PID = 0x08
    SET_TELEMETRY = 0x09
    RESET_ENCODERS = 0x0A
    SET_WATCHDOG = 0x0B
    PROFILE_BEGIN = 0x0C
    PROFILE_DATA = 0x0D
    PROFILE_START = 0x0E
    SET_SYNC = 0x0F
    GET_SETTINGS = 0x10
    SET_SETTINGS = 0x11
    RESET_SETTINGS = 0x12
    HELLO_REPLY = 0x40
    ACK = 0x41
    NACK = 0x42
    TELEMETRY = 0x43
    EVENT = 0x44
    SETTINGS = 0x45
    GROUND_TRUTH = 0x70


class HeaderFlag(IntFlag):
    """Header ``flags`` bits; the other bits are reserved (sent 0, ignored on receipt)."""

    RETRANSMIT = 0x01


class ErrorCode(IntEnum):
    """``NACK.error`` (spec §5)."""

    E_UNKNOWN_TYPE = 1
    E_BAD_LENGTH = 2
    E_BAD_WHEEL = 3
    E_OUT_OF_RANGE = 4
    E_ESTOP_ACTIVE = 5
    E_PROFILE_TOO_LONG = 6
    E_PROFILE_INCOMPLETE = 7
    E_PROFILE_ORDER = 8
    E_BAD_KIND = 9
    E_NOT_SUPPORTED = 10


class TelemetryFlag(IntFlag):
    """``TELEMETRY.flags`` bits; bits 8-15 are reserved."""

    HOST_TIMEOUT = 1 << 0
    ESTOP = 1 << 1
    PROFILE_RUNNING = 1 << 2
    CONTROL_OVERRUN = 1 << 3
    RX_ERROR = 1 << 4
    MCU_WATCHDOG_RESET = 1 << 5
    SATURATED0 = 1 << 6
    SATURATED1 = 1 << 7
    SYNC_LED = 1 << 8


class WheelMode(IntEnum):
    """``TELEMETRY.mode0`` / ``mode1``."""

    IDLE = 0
    DUTY = 1
    SPEED = 2
    PROFILE = 3


class EventCode(IntEnum):
    """``EVENT.event``."""

    BOOT = 1
    HOST_TIMEOUT = 2
    ESTOP = 3
    ESTOP_CLEARED = 4
    PROFILE_DONE = 5
    PROFILE_ABORTED = 6
    SYNC_EDGE = 7
    SETTINGS_SAVED = 8


class Board(IntEnum):
    """``HELLO_REPLY.board``."""

    UNO = 1
    MEGA2560 = 2
    VIRTUAL = 3


class Capability(IntFlag):
    """``HELLO_REPLY.capabilities`` bits."""

    CLOSED_LOOP_SPEED = 1 << 0
    TIME_PROFILES = 1 << 1
    ANGLE_PROFILES = 1 << 2
    GROUND_TRUTH = 1 << 3
    HW_WATCHDOG = 1 << 4
    RT_ESTOP = 1 << 5
    SYNC_OUTPUT = 1 << 6
    SETTINGS = 1 << 7


class SettingsStatus(IntEnum):
    """``HELLO_REPLY.settings``: where the settings in force came from (spec §3.2)."""

    STORED = 0
    MIGRATED = 1
    BLANK = 2
    CORRUPT = 3


class WheelMask(IntFlag):
    """``mask`` fields: which wheels a command addresses."""

    WHEEL0 = 0x01
    WHEEL1 = 0x02
    BOTH = 0x03


class ProfileKind(IntEnum):
    """``PROFILE_BEGIN.kind`` (spec §4.1)."""

    DUTY_TIME = 0
    SPEED_TIME = 1
    SPEED_ANGLE = 2
    DUTY_ANGLE = 3


class ProfileOption(IntFlag):
    """``PROFILE_BEGIN.options`` bits."""

    REPEAT = 0x01
    HOLD = 0x02


# ---------------------------------------------------------------------------------------------
# Host to device


class Hello(NamedTuple):
    """Opens a session; the device answers with :class:`HelloReply`."""

    protocol_version: U16
    schema_hash: U32


class Heartbeat(NamedTuple):
    """Keeps the host watchdog fed while the host is idle."""


class SetDuty(NamedTuple):
    """Open-loop duty in [-1, 1] for the wheels in ``mask``."""

    mask: U8
    duty0: F32
    duty1: F32


class SetSpeed(NamedTuple):
    """Closed-loop speed setpoints (rad/s) for the wheels in ``mask``."""

    mask: U8
    speed0_rad_s: F32
    speed1_rad_s: F32


class Stop(NamedTuple):
    """Both wheels to duty 0 open loop; always accepted."""


class Estop(NamedTuple):
    """Emergency stop, acted on in the device's receive interrupt."""


class ClearEstop(NamedTuple):
    """Releases the emergency-stop latch."""


class SetPid(NamedTuple):
    """Speed-controller gains for the wheels in ``mask``, in duty units."""

    mask: U8
    kp: F32
    ki: F32
    kd: F32
    kff: F32


class SetTelemetry(NamedTuple):
    """Telemetry rate (0 = off); ``ground_truth`` 1 asks a simulated device for GROUND_TRUTH."""

    rate_hz: U16
    ground_truth: U8


class ResetEncoders(NamedTuple):
    """Zeroes the encoder counts of the wheels in ``mask``."""

    mask: U8


class SetWatchdog(NamedTuple):
    """Host-watchdog timeout, 50..10000 ms."""

    timeout_ms: U16


class ProfileBegin(NamedTuple):
    """Starts loading a profile table of ``n_points`` points for one wheel."""

    wheel: U8
    kind: U8
    n_points: U8
    options: U8
    duration_s: F32


class ProfileData(NamedTuple):
    """Up to 6 profile points; ``count`` of the 6 slots of ``points`` are valid."""

    wheel: U8
    first_index: U8
    count: U8  # type: ignore[assignment]  # the spec's name; shadows tuple.count on purpose
    reserved: U8
    points: Annotated[Points, POINTS]


class ProfileStart(NamedTuple):
    """Starts the loaded profiles of the wheels in ``mask`` at the same control tick."""

    mask: U8


NAME_BYTES = 12
"""Length of the settings record's ``name`` (ASCII, zero-padded)."""
Name = Annotated[bytes, Array("u8", NAME_BYTES)]


class GetSettings(NamedTuple):
    """Asks for the settings record; answered with :class:`Settings`."""


class SetSettings(NamedTuple):
    """A whole settings record to put in force and store (spec §3.2)."""

    counts_per_rev: U16
    enc0_reverse: U8
    enc1_reverse: U8
    motor0_reverse: U8
    motor1_reverse: U8
    watchdog_ms: U16
    telemetry_hz: U16
    kp0: F32
    ki0: F32
    kd0: F32
    kff0: F32
    kp1: F32
    ki1: F32
    kd1: F32
    kff1: F32
    name: Name


class ResetSettings(NamedTuple):
    """Puts the device's default settings in force and stores them."""


class SetSync(NamedTuple):
    """Starts (``enable`` 1) or stops (0) the sync output; ``seed`` 0 keeps the generator."""

    enable: U8
    seed: U16


# ---------------------------------------------------------------------------------------------
# Device to host


class HelloReply(NamedTuple):
    """The device's identity, limits and capabilities, answering HELLO ``hello_seq``."""

    hello_seq: U16
    protocol_version: U16
    schema_hash: U32
    fw_major: U8
    fw_minor: U8
    fw_patch: U8
    board: U8
    n_wheels: U8
    max_profile_points: U8
    counts_per_rev: U16
    control_rate_hz: U16
    max_telemetry_hz: U16
    watchdog_ms: U16
    baud: U32
    capabilities: U32
    settings: U8


class Ack(NamedTuple):
    """Command ``cmd_seq``/``cmd_type`` accepted; ``value`` depends on the command."""

    cmd_seq: U16
    cmd_type: U8
    reserved: U8
    value: I32


class Nack(NamedTuple):
    """Command ``cmd_seq``/``cmd_type`` refused with ``error`` (:class:`ErrorCode`)."""

    cmd_seq: U16
    cmd_type: U8
    error: U8
    detail: I32


class Telemetry(NamedTuple):
    """One control tick's state, sent at the granted telemetry rate."""

    t_us: U32
    tel_seq: U32
    enc0: I32
    enc1: I32
    w0_rad_s: F32
    w1_rad_s: F32
    sp0_rad_s: F32
    sp1_rad_s: F32
    duty0_q15: I16
    duty1_q15: I16
    flags: U16
    mode0: U8
    mode1: U8
    loop_max_us: U16
    overruns: U16
    rx_errors: U16
    rx_overflows: U16


class Event(NamedTuple):
    """Something happened on the device (:class:`EventCode`)."""

    t_us: U32
    event: U8
    wheel: U8
    detail: U16


class Settings(NamedTuple):
    """The settings record in force, answering GET_SETTINGS ``cmd_seq`` (fields as SetSettings)."""

    cmd_seq: U16
    counts_per_rev: U16
    enc0_reverse: U8
    enc1_reverse: U8
    motor0_reverse: U8
    motor1_reverse: U8
    watchdog_ms: U16
    telemetry_hz: U16
    kp0: F32
    ki0: F32
    kd0: F32
    kff0: F32
    kp1: F32
    ki1: F32
    kd1: F32
    kff1: F32
    name: Name

    def record(self) -> SetSettings:
        """The record without ``cmd_seq``: what SET_SETTINGS would send back."""
        return SetSettings(*self[1:])


# ---------------------------------------------------------------------------------------------
# Simulated devices only


class GroundTruth(NamedTuple):
    """The simulated body's true state at the tick of the telemetry frame before it."""

    t_us: U32
    x_m: F32
    y_m: F32
    theta_rad: F32
    vx_m_s: F32
    vy_m_s: F32
    wz_rad_s: F32
    normal_n: F32
    friction_x_n: F32
    friction_y_n: F32
    phi0_rad: F32
    phi1_rad: F32
    contact: U8
    sync_led: U8
    reserved2: U16


Message = (
    Hello
    | Heartbeat
    | SetDuty
    | SetSpeed
    | Stop
    | Estop
    | ClearEstop
    | SetPid
    | SetTelemetry
    | ResetEncoders
    | SetWatchdog
    | ProfileBegin
    | ProfileData
    | ProfileStart
    | SetSync
    | GetSettings
    | SetSettings
    | ResetSettings
    | HelloReply
    | Ack
    | Nack
    | Telemetry
    | Event
    | Settings
    | GroundTruth
)
"""Any message of protocol version 2."""


# ---------------------------------------------------------------------------------------------
# Layout


@dataclass(frozen=True)
class FieldLayout:
    """One payload field: its name, wire type (a scalar name or an :class:`Array`), offset."""

    name: str
    wtype: str | Array
    offset: int

    @property
    def size(self) -> int:
        """Bytes of the field on the wire."""
        return self.wtype.size if isinstance(self.wtype, Array) else SCALAR_SIZES[self.wtype]

    @property
    def spelling(self) -> str:
        """The field's type as the schema text writes it (spec §3)."""
        return self.wtype.spelling if isinstance(self.wtype, Array) else self.wtype


@dataclass(frozen=True)
class MessageSpec:
    """Wire layout of one message type, derived from its class.

    The payload is one flat ``struct`` record; ``flatten`` and ``build`` convert between a message
    and that record's value tuple (they differ from ``tuple(msg)`` and ``cls._make`` only for
    messages with an array of records, whose elements are nested). ``build`` skips ``_make``'s
    length check, which the fixed-size ``struct`` record makes redundant, because it runs once per
    received frame.
    """

    type: MsgType
    cls: builtins.type[Any]
    layout: tuple[FieldLayout, ...]
    """Every field in payload order, with its offset: what the C++ header is generated from."""
    struct: struct.Struct
    flatten: Callable[[Any], tuple[Any, ...]]
    build: Callable[[tuple[Any, ...]], Any]

    @property
    def name(self) -> str:
        """The spec's name of the type, e.g. ``SET_DUTY``."""
        return self.type.name

    @property
    def fields(self) -> tuple[tuple[str, str], ...]:
        """(name, schema spelling of the type) in payload order, e.g. ``("mask", "u8")``."""
        return tuple((f.name, f.spelling) for f in self.layout)

    @property
    def size(self) -> int:
        """Payload size in bytes."""
        return self.struct.size

    def pack(self, msg: Any) -> bytes:
        """The payload bytes of ``msg`` (raises ``struct.error`` on out-of-range values)."""
        return self.struct.pack(*self.flatten(msg))

    def unpack(self, buf: bytes | bytearray, offset: int = 4) -> Any:
        """The message whose payload starts at ``offset`` of ``buf`` (default: after a header)."""
        return self.build(self.struct.unpack_from(buf, offset))


def _struct_code(wtype: str | Array) -> str:
    if not isinstance(wtype, Array):
        return STRUCT_CODES[wtype]
    if wtype.element == "u8":
        return f"{wtype.n}s"  # bytes
    if isinstance(wtype.element, str):
        return STRUCT_CODES[wtype.element] * wtype.n
    return "".join(STRUCT_CODES[ftype] for _, ftype in wtype.element.fields) * wtype.n


def _make_spec(msg_type: MsgType, cls: type[Any]) -> MessageSpec:
    hints = get_type_hints(cls, include_extras=True)
    layout = []
    offset = 0
    for name in cls._fields:
        wtype = hints[name].__metadata__[0]
        layout.append(FieldLayout(name, wtype, offset))
        offset += layout[-1].size
    st = struct.Struct("<" + "".join(_struct_code(f.wtype) for f in layout))
    assert st.size == offset, f"{cls.__name__}: struct size {st.size} != {offset}"
    nested = [(i, f.wtype) for i, f in enumerate(layout) if isinstance(f.wtype, Array)]
    nested = [(i, a) for i, a in nested if a.element != "u8"]
    if not nested:
        build: Callable[[tuple[Any, ...]], Any] = functools.partial(tuple.__new__, cls)
        return MessageSpec(msg_type, cls, tuple(layout), st, tuple, build)
    flatten, build = _array_codec(msg_type.name, cls, tuple(layout))
    return MessageSpec(msg_type, cls, tuple(layout), st, flatten, build)


def _array_codec(
    name: str, cls: type[Any], layout: tuple[FieldLayout, ...]
) -> tuple[Callable[[Any], tuple[Any, ...]], Callable[[tuple[Any, ...]], Any]]:
    """``flatten`` and ``build`` for a message with arrays (other than ``u8`` arrays)."""
    widths: list[tuple[int, Array | None]] = []  # per field: (flat values, array or None)
    for f in layout:
        if isinstance(f.wtype, Array) and f.wtype.element != "u8":
            per = 1 if isinstance(f.wtype.element, str) else len(f.wtype.element.fields)
            widths.append((per * f.wtype.n, f.wtype))
        else:
            widths.append((1, None))

    def flatten(msg: Any) -> tuple[Any, ...]:
        flat: list[Any] = []
        for value, (_, array), f in zip(msg, widths, layout, strict=True):
            if array is None:
                flat.append(value)
                continue
            if len(value) != array.n:
                raise ValueError(f"{name}.{f.name} needs exactly {array.n}, got {len(value)}")
            if isinstance(array.element, str):
                flat.extend(value)
            else:
                flat.extend(c for element in value for c in element)
        return tuple(flat)

    def build(v: tuple[Any, ...]) -> Any:
        out: list[Any] = []
        i = 0
        for width, array in widths:
            if array is None:
                out.append(v[i])
            elif isinstance(array.element, str):
                out.append(tuple(v[i : i + width]))
            else:
                k = len(array.element.fields)
                out.append(tuple(tuple(v[j : j + k]) for j in range(i, i + width, k)))
            i += width
        return cls(*out)

    return flatten, build


MESSAGES: tuple[MessageSpec, ...] = tuple(
    _make_spec(t, c)
    for t, c in (
        (MsgType.HELLO, Hello),
        (MsgType.HEARTBEAT, Heartbeat),
        (MsgType.SET_DUTY, SetDuty),
        (MsgType.SET_SPEED, SetSpeed),
        (MsgType.STOP, Stop),
        (MsgType.ESTOP, Estop),
        (MsgType.CLEAR_ESTOP, ClearEstop),
        (MsgType.SET_PID, SetPid),
        (MsgType.SET_TELEMETRY, SetTelemetry),
        (MsgType.RESET_ENCODERS, ResetEncoders),
        (MsgType.SET_WATCHDOG, SetWatchdog),
        (MsgType.PROFILE_BEGIN, ProfileBegin),
        (MsgType.PROFILE_DATA, ProfileData),
        (MsgType.PROFILE_START, ProfileStart),
        (MsgType.SET_SYNC, SetSync),
        (MsgType.GET_SETTINGS, GetSettings),
        (MsgType.SET_SETTINGS, SetSettings),
        (MsgType.RESET_SETTINGS, ResetSettings),
        (MsgType.HELLO_REPLY, HelloReply),
        (MsgType.ACK, Ack),
        (MsgType.NACK, Nack),
        (MsgType.TELEMETRY, Telemetry),
        (MsgType.EVENT, Event),
        (MsgType.SETTINGS, Settings),
        (MsgType.GROUND_TRUTH, GroundTruth),
    )
)
"""Every message type of version 1, in increasing type order."""

SPEC_BY_TYPE: dict[int, MessageSpec] = {spec.type.value: spec for spec in MESSAGES}
SPEC_BY_CLASS: dict[type[Any], MessageSpec] = {spec.cls: spec for spec in MESSAGES}


def message_type(msg: Message) -> MsgType:
    """The header type of a message object."""
    return SPEC_BY_CLASS[type(msg)].type


def spec_of(msg_type: int | str) -> MessageSpec:
    """The layout of a message type given by number or by spec name (``"TELEMETRY"``)."""
    if isinstance(msg_type, str):
        return SPEC_BY_TYPE[MsgType[msg_type].value]
    return SPEC_BY_TYPE[msg_type]


def profile_data(wheel: int, first_index: int, points: Sequence[Point]) -> ProfileData:
    """A PROFILE_DATA chunk of 1..6 points, unused slots zeroed and ``count`` set."""
    if not 1 <= len(points) <= PROFILE_DATA_POINTS:
        raise ValueError(f"a PROFILE_DATA chunk carries 1..6 points, got {len(points)}")
    padded = [(float(x), float(y)) for x, y in points]
    padded += [(0.0, 0.0)] * (PROFILE_DATA_POINTS - len(padded))
    slots: Points = (padded[0], padded[1], padded[2], padded[3], padded[4], padded[5])
    return ProfileData(wheel, first_index, len(points), 0, slots)
