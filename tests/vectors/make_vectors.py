"""Regenerate ``tests/vectors/protocol.json``, the golden vectors of the wire protocol.

Run ``.venv/bin/python tests/vectors/make_vectors.py`` after a change to ``docs/protocol.md``
and review the diff. Every vector is an object with ``name``, ``description``, ``type`` (the spec's
name), ``type_id``, the header ``seq`` and ``flags``, ``fields`` (the payload fields by their spec
names; ``points`` of PROFILE_DATA as a list of 6 ``[x, y]`` pairs), ``raw_hex`` (header, payload
and CRC before COBS) and ``frame_hex`` (the whole frame on the wire, trailing ``00`` included).

Choices the vectors pin:

- Floats are finite and exactly representable in binary32 and are written as the exact decimal of
  that value, so that any JSON reader that parses to a double and rounds to float gets the same
  bits. NaN and infinities are not in the vectors (JSON has no spelling for them); the codecs
  carry them as any other binary32 bit pattern, and the receiver of a command validates them.
- A run of 254 or more non-zero bytes, the case where COBS emits a 0xFF code, cannot occur: a raw
  frame has at most 62 bytes. The longest frames of this version (60 bytes on the wire) are here.

The codec that writes this file is not its only check: the tests also build frames byte by byte
from the spec with an independent CRC and COBS (``tests/protocol_reference.py``), and the C++
codec must reproduce every vector.
"""

from __future__ import annotations

import json
import struct
import sys
from pathlib import Path
from typing import Any

from eccbridge import protocol as p

OUT = Path(__file__).with_name("protocol.json")


def f32(x: float) -> float:
    """``x`` rounded to binary32, as a Python float."""
    value: float = struct.unpack("<f", struct.pack("<f", x))[0]
    return value


def vector(name: str, description: str, msg: p.Message, seq: int, flags: int = 0) -> dict[str, Any]:
    """One vector: ``msg`` under header ``seq``/``flags``, with its raw and wire bytes."""
    spec = p.SPEC_BY_CLASS[type(msg)]
    fields: dict[str, Any] = {}
    for field, value in msg._asdict().items():
        if isinstance(value, bytes):  # a byte array (the settings' name), as on the wire
            size = next(f.size for f in spec.layout if f.name == field)
            fields[field] = list(value.ljust(size, b"\0"))
        else:
            fields[field] = [list(pt) for pt in value] if field == "points" else value
    frame = p.encode(msg, seq, flags)
    raw = p.cobs_decode(frame[:-1])
    return {
        "name": name,
        "description": description,
        "type": spec.name,
        "type_id": spec.type.value,
        "seq": seq,
        "flags": flags,
        "fields": fields,
        "raw_hex": raw.hex(),
        "frame_hex": frame.hex(),
    }


def build() -> list[dict[str, Any]]:
    """All vectors, in a stable order."""
    pi = f32(3.141592653589793)
    v = [
        vector(
            "hello",
            "HELLO of this version with the real schema hash",
            p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH),
            1,
        ),
        vector("heartbeat", "empty payload: the shortest frame (8 bytes)", p.Heartbeat(), 2),
        vector(
            "heartbeat_seq_max_retransmit",
            "seq 65535 and the RETRANSMIT flag",
            p.Heartbeat(),
            65535,
            p.HeaderFlag.RETRANSMIT,
        ),
        vector("heartbeat_seq_zero", "seq 0: zero bytes in the header", p.Heartbeat(), 0),
        vector(
            "set_duty",
            "both wheels, a negative duty",
            p.SetDuty(p.WheelMask.BOTH, 0.5, -0.25),
            3,
        ),
        vector(
            "set_duty_zeros",
            "duty 0.0 and -0.0: eight zero-ish bytes, several COBS blocks",
            p.SetDuty(p.WheelMask.WHEEL0, 0.0, -0.0),
            4,
        ),
        vector(
            "set_speed",
            "speed setpoints in rad/s, negative and f32-rounded",
            p.SetSpeed(p.WheelMask.WHEEL1, f32(12.3), f32(-40.0)),
            5,
        ),
        vector("stop", "empty payload", p.Stop(), 6),
        vector("estop", "empty payload, the frame the firmware checks in its ISR", p.Estop(), 7),
        vector(
            "estop_retransmit",
            "ESTOP re-sent with RETRANSMIT",
            p.Estop(),
            0x1234,
            p.HeaderFlag.RETRANSMIT,
        ),
        vector("clear_estop", "empty payload", p.ClearEstop(), 8),
        vector(
            "set_pid",
            "four gains, one of them 0",
            p.SetPid(p.WheelMask.BOTH, f32(0.02), f32(0.5), 0.0, f32(0.0241)),
            9,
        ),
        vector("set_telemetry", "1785 Hz with ground truth", p.SetTelemetry(1785, 1), 10),
        vector("set_telemetry_off", "rate 0: payload all zero", p.SetTelemetry(0, 0), 11),
        vector("reset_encoders", "both wheels", p.ResetEncoders(p.WheelMask.BOTH), 12),
        vector("set_watchdog", "500 ms", p.SetWatchdog(500), 13),
        vector(
            "profile_begin",
            "angle profile, 24 points, hold",
            p.ProfileBegin(0, p.ProfileKind.SPEED_ANGLE, 24, p.ProfileOption.HOLD, 10.0),
            14,
        ),
        vector(
            "profile_data_full",
            "6 points: maximum host frame (60 bytes on the wire)",
            p.ProfileData(
                1,
                6,
                6,
                0,
                (
                    (f32(1.0471975511965976), 20.0),
                    (f32(2.0943951023931953), f32(25.5)),
                    (pi, 30.0),
                    (f32(4.1887902047863905), f32(-25.5)),
                    (f32(5.235987755982989), -20.0),
                    (f32(6.0), f32(0.125)),
                ),
            ),
            15,
        ),
        vector(
            "profile_data_partial",
            "2 of 6 slots used, the rest zeros",
            p.profile_data(0, 0, [(0.0, 0.0), (0.5, 0.75)]),
            16,
        ),
        vector("profile_start", "both wheels", p.ProfileStart(p.WheelMask.BOTH), 17),
        vector("set_sync", "the sync output on, with a seed", p.SetSync(1, 0xBEEF), 18),
        vector("set_sync_off", "the sync output off, seed 0 (kept)", p.SetSync(0, 0), 19),
        vector("get_settings", "empty payload", p.GetSettings(), 20),
        vector(
            "set_settings",
            "a whole record: the largest host frame (62 bytes), a name of 12 characters",
            p.SetSettings(
                1200,
                1,
                0,
                0,
                1,
                750,
                100,
                f32(0.12),
                1.5,
                0.0,
                f32(0.058),
                f32(0.09),
                2.0,
                f32(0.001),
                0.0625,
                b"Rig 7 (lab)~",
            ),
            21,
        ),
        vector("reset_settings", "empty payload", p.ResetSettings(), 22),
        vector(
            "hello_reply_uno",
            "an Uno at 1 Mbaud with all capabilities but ground truth",
            p.HelloReply(
                1,
                p.PROTOCOL_VERSION,
                p.SCHEMA_HASH,
                0,
                1,
                2,
                p.Board.UNO,
                2,
                64,
                1200,
                1000,
                1428,
                500,
                1000000,
                p.Capability.CLOSED_LOOP_SPEED
                | p.Capability.TIME_PROFILES
                | p.Capability.ANGLE_PROFILES
                | p.Capability.HW_WATCHDOG
                | p.Capability.RT_ESTOP
                | p.Capability.SYNC_OUTPUT
                | p.Capability.SETTINGS,
                p.SettingsStatus.CORRUPT,
            ),
            0,
        ),
        vector("ack", "ACK of SET_TELEMETRY with the granted rate", p.Ack(10, 0x09, 0, 1000), 1),
        vector(
            "ack_negative",
            "i32 value -1 (bytes ff ff ff ff) and cmd_seq 65535",
            p.Ack(0xFFFF, 0x0D, 0, -1),
            2,
        ),
        vector("ack_int32_min", "i32 value -2^31", p.Ack(0x8000, 0x0D, 0, -(2**31)), 3),
        vector(
            "nack",
            "E_OUT_OF_RANGE on field 1 of SET_DUTY",
            p.Nack(3, 0x03, p.ErrorCode.E_OUT_OF_RANGE, 1),
            4,
        ),
        vector(
            "telemetry",
            "a running closed-loop wheel: negative counts, i16 duty, flags",
            p.Telemetry(
                4_294_000_000,
                123456,
                -1200,
                987654,
                f32(-12.345),
                f32(31.4159),
                -12.0,
                f32(31.4),
                -16384,
                32767,
                p.TelemetryFlag.SATURATED1 | p.TelemetryFlag.RX_ERROR | p.TelemetryFlag.SYNC_LED,
                p.WheelMode.SPEED,
                p.WheelMode.PROFILE,
                612,
                3,
                65535,
                1,
            ),
            0x0102,
        ),
        vector(
            "telemetry_idle",
            "everything 0: a payload of 48 zero bytes, 49 COBS blocks",
            p.Telemetry(0, 0, 0, 0, 0.0, 0.0, 0.0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0, 0),
            0,
        ),
        vector(
            "telemetry_no_zero",
            "no zero byte in the raw frame: a single COBS block",
            p.Telemetry(
                0x11223344,
                0x01010101,
                -1,
                0x7FFFFFFF,
                f32(1.1),
                f32(-2.2),
                f32(3.3),
                f32(-4.4),
                -32768,
                0x0101,
                0x0101,
                1,
                2,
                0xFFFF,
                0x0102,
                0x0304,
                0x0506,
            ),
            0x0101,
        ),
        vector(
            "event_boot",
            "EVENT(BOOT) with MCUSR bits",
            p.Event(1500, p.EventCode.BOOT, 0, 0x08),
            0,
        ),
        vector(
            "event_profile_done",
            "EVENT(PROFILE_DONE) on wheel 1",
            p.Event(987654321, p.EventCode.PROFILE_DONE, 1, 0),
            77,
        ),
        vector(
            "settings",
            "SETTINGS answering GET_SETTINGS: the largest frame (64 bytes), a short name",
            p.Settings(
                20,
                1920,
                0,
                0,
                0,
                0,
                500,
                0,
                f32(0.1),
                1.0,
                0.0,
                f32(0.058),
                f32(0.1),
                1.0,
                0.0,
                f32(0.058),
                b"rig-1",
            ),
            79,
        ),
        vector(
            "event_settings_saved",
            "EVENT(SETTINGS_SAVED)",
            p.Event(2_500_000, p.EventCode.SETTINGS_SAVED, 0, 0),
            80,
        ),
        vector(
            "event_sync_edge",
            "EVENT(SYNC_EDGE): edge 65535 (off) at a tick time",
            p.Event(61_234_000, p.EventCode.SYNC_EDGE, 0, 0xFFFF),
            78,
        ),
        vector(
            "ground_truth",
            "maximum device frame (60 bytes on the wire), tiny and huge floats",
            p.GroundTruth(
                5_000_000,
                f32(0.123),
                f32(-0.0456),
                pi,
                f32(0.01),
                f32(-0.002),
                f32(1.5),
                f32(9.81),
                f32(-0.3),
                f32(0.25),
                f32(3.4028234663852886e38),
                f32(1.401298464324817e-45),
                1,
                1,
                0,
            ),
            0xFFFE,
        ),
    ]
    return v


def render(vectors: list[dict[str, Any]]) -> str:
    """The JSON text of the file: one vector per block, stable formatting."""
    return json.dumps(vectors, indent=1) + "\n"


def main() -> int:
    OUT.write_text(render(build()))
    print(f"wrote {OUT} ({len(build())} vectors)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
