"""Message classes, encoding and single-frame decoding of the Python codec."""

from __future__ import annotations

import math
import struct
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from protocol_reference import PAYLOAD_SIZES, ref_cobs_decode, ref_cobs_encode, ref_crc16

from eccbridge import protocol as p

INT_RANGES = {
    "u8": (0, 0xFF),
    "i8": (-0x80, 0x7F),
    "u16": (0, 0xFFFF),
    "i16": (-0x8000, 0x7FFF),
    "u32": (0, 0xFFFFFFFF),
    "i32": (-0x80000000, 0x7FFFFFFF),
}
f32s = st.floats(width=32, allow_nan=True, allow_infinity=True)


def field_strategy(ftype: str) -> st.SearchStrategy[Any]:
    if ftype == "f32":
        return f32s
    if ftype == p.messages.POINTS_FTYPE:
        return st.tuples(*[st.tuples(f32s, f32s)] * 6)
    if ftype == f"u8[{p.NAME_BYTES}]":
        return st.binary(min_size=p.NAME_BYTES, max_size=p.NAME_BYTES)
    lo, hi = INT_RANGES[ftype]
    return st.integers(lo, hi)


def message_strategy(spec: p.MessageSpec) -> st.SearchStrategy[Any]:
    return st.builds(spec.cls, *[field_strategy(ftype) for _, ftype in spec.fields])


any_message = st.sampled_from(p.MESSAGES).flatmap(message_strategy)


def same(a: Any, b: Any) -> bool:
    """Equality where NaN equals NaN (a decoded NaN is still a NaN)."""
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or (
            a == b and math.copysign(1, a) == math.copysign(1, b)
        )
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    return bool(a == b) and type(a) is type(b)


def test_crc_check_value() -> None:
    assert p.crc16_ccitt(b"123456789") == 0x29B1
    assert ref_crc16(b"123456789") == 0x29B1


def test_every_type_of_the_spec_has_a_class() -> None:
    assert {s.type.value: s.size for s in p.MESSAGES} == PAYLOAD_SIZES
    assert [s.type for s in p.MESSAGES] == sorted(p.MsgType)
    assert all(p.wire_size(s.size) <= p.MAX_FRAME for s in p.MESSAGES)
    assert max(p.wire_size(s.size) for s in p.MESSAGES) == p.MAX_FRAME == 64


@settings(max_examples=400, deadline=None)
@given(msg=any_message, seq=st.integers(0, 0xFFFF), flags=st.integers(0, 0xFF))
def test_round_trip_every_message(msg: p.Message, seq: int, flags: int) -> None:
    frame = p.encode(msg, seq, flags)
    assert frame.endswith(b"\0") and 0 not in frame[:-1]
    assert len(frame) == p.wire_size(p.SPEC_BY_CLASS[type(msg)].size)
    decoded = p.decode(frame)
    assert decoded.type == p.message_type(msg)
    assert (decoded.seq, decoded.flags) == (seq, flags)
    assert type(decoded.msg) is type(msg)
    assert same(tuple(decoded.msg), tuple(msg))
    # The independent model accepts the frame and sees the same payload bytes.
    raw = ref_cobs_decode(frame[:-1])
    assert raw is not None and ref_crc16(raw[:-2]) == raw[-2] | raw[-1] << 8
    assert ref_cobs_encode(raw) == frame[:-1]


@pytest.mark.parametrize("spec", p.MESSAGES, ids=lambda s: s.name)
def test_message_fields_are_the_spec_names(spec: p.MessageSpec) -> None:
    assert spec.cls._fields == tuple(name for name, _ in spec.fields)
    assert p.spec_of(spec.name) is spec and p.spec_of(spec.type.value) is spec


def test_profile_data_points_are_six_pairs() -> None:
    msg = p.profile_data(1, 12, [(0.0, 1.0), (0.5, -2.0)])
    assert msg.count == 2 and msg.first_index == 12 and msg.reserved == 0
    assert msg.points == ((0.0, 1.0), (0.5, -2.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
    assert p.decode(p.encode(msg, 1)).msg == msg
    with pytest.raises(ValueError):
        p.profile_data(0, 0, [])
    with pytest.raises(ValueError):
        p.profile_data(0, 0, [(0.0, 0.0)] * 7)
    short = p.ProfileData(0, 0, 1, 0, ((0.0, 0.0),))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="exactly 6"):
        p.encode(short, 1)


@pytest.mark.parametrize(
    "msg",
    [
        p.SetTelemetry(65536, 0),
        p.ResetEncoders(-1),
        p.Ack(0, 0, 0, 2**31),
        p.SetDuty(1, 1e39, 0.0),
    ],
    ids=["u16-overflow", "u8-negative", "i32-overflow", "f32-overflow"],
)
def test_encode_refuses_out_of_range_values(msg: p.Message) -> None:
    with pytest.raises(ValueError, match="cannot encode"):
        p.encode(msg, 0)


def test_encode_refuses_non_messages() -> None:
    with pytest.raises(TypeError):
        p.encode((1, 2), 0)  # type: ignore[arg-type]


def test_encode_header_out_of_range() -> None:
    with pytest.raises(ValueError):
        p.encode(p.Heartbeat(), 65536)
    with pytest.raises(ValueError):
        p.encode(p.Heartbeat(), 0, 256)


def test_nan_and_infinity_travel_as_binary32() -> None:
    msg = p.SetDuty(1, math.inf, math.nan)
    frame = p.encode(msg, 0)
    raw = p.cobs_decode(frame[:-1])
    assert raw[5:13] == struct.pack("<ff", math.inf, math.nan)
    back = p.decode(frame).msg
    assert isinstance(back, p.SetDuty) and back.duty0 == math.inf and math.isnan(back.duty1)


@pytest.mark.parametrize(
    ("frame", "cause"),
    [
        (b"", p.DropCause.LENGTH),
        (b"\x05\x01\x02\x00", p.DropCause.COBS),
        (b"\x09\x01\x02\x03", p.DropCause.COBS),
        (b"\x05\x01\x02\x03\x04", p.DropCause.LENGTH),
        (b"\x40" + b"\x01" * 63, p.DropCause.LENGTH),
    ],
    ids=["empty", "zero-inside", "code-past-end", "too-short", "too-long"],
)
def test_decode_raises_with_cause(frame: bytes, cause: p.DropCause) -> None:
    with pytest.raises(p.FrameError) as info:
        p.decode(frame)
    assert info.value.cause is cause


def test_decode_causes_crc_type_length() -> None:
    good = bytearray(p.encode(p.SetWatchdog(500), 3))
    good[3] ^= 0x10
    with pytest.raises(p.FrameError) as info:
        p.decode(bytes(good))
    assert info.value.cause is p.DropCause.CRC
    with pytest.raises(p.FrameError) as info:
        p.decode(p.encode_raw(0x3F, 1, 0, b""))
    assert info.value.cause is p.DropCause.UNKNOWN_TYPE
    with pytest.raises(p.FrameError) as info:
        p.decode(p.encode_raw(p.MsgType.SET_WATCHDOG, 1, 0, b"\x01\x02\x03"))
    assert info.value.cause is p.DropCause.LENGTH
    assert p.decode(p.encode_raw(p.MsgType.SET_WATCHDOG, 1, 0, b"\xf4\x01")).msg == p.SetWatchdog(
        500
    )


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=700))
def test_general_cobs_round_trip(data: bytes) -> None:
    encoded = p.cobs_encode(data)
    assert 0 not in encoded
    assert p.cobs_decode(encoded) == data
    if len(data) < 254:
        assert encoded == ref_cobs_encode(data)


def test_general_cobs_long_runs() -> None:
    for n in (253, 254, 255, 508, 600):
        data = bytes(range(1, 256)) * 3
        data = data[:n]
        encoded = p.cobs_encode(data)
        assert encoded[0] == (0xFF if n >= 254 else n + 1)
        assert p.cobs_decode(encoded) == data
        assert p.cobs_decode(p.cobs_encode(data + b"\0" + data)) == data + b"\0" + data


@pytest.mark.parametrize("bad", [b"\x00", b"\x03\x01", b"\x03\x00\x01"])
def test_general_cobs_rejects(bad: bytes) -> None:
    with pytest.raises(p.CobsError):
        p.cobs_decode(bad)


def test_enums_compare_as_ints() -> None:
    members: list[tuple[int, int]] = [
        (p.ErrorCode.E_ESTOP_ACTIVE, 5),
        (p.TelemetryFlag.SATURATED1, 0x80),
        (p.Capability.RT_ESTOP, 0x20),
        (p.EventCode.PROFILE_ABORTED, 6),
        (p.ProfileKind.DUTY_ANGLE, 3),
        (p.ProfileOption.HOLD, 2),
        (p.Board.VIRTUAL, 3),
        (p.WheelMode.PROFILE, 3),
        (p.HeaderFlag.RETRANSMIT, 1),
    ]
    assert all(member == value for member, value in members)
    frame = p.decode(p.encode(p.Nack(1, p.MsgType.SET_DUTY, p.ErrorCode.E_BAD_WHEEL, 0), 9))
    assert isinstance(frame.msg, p.Nack) and frame.msg.error == p.ErrorCode.E_BAD_WHEEL
