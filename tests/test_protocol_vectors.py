"""The golden vectors of tests/vectors/protocol.json against the Python codec and the spec."""

from __future__ import annotations

import importlib.util
import json
import math
import struct
from pathlib import Path
from typing import Any

import pytest
from golden_vectors import message_from_json
from protocol_reference import PAYLOAD_SIZES, ref_cobs_encode, ref_frame

from eccbridge import protocol as p

VECTORS_PATH = Path(__file__).parent / "vectors" / "protocol.json"
VECTORS: list[dict[str, Any]] = json.loads(VECTORS_PATH.read_text())
BY_NAME = {v["name"]: v for v in VECTORS}


def message_from_fields(vector: dict[str, Any]) -> p.Message:
    msg: p.Message = message_from_json(vector["type"], vector["fields"])
    return msg


def f32_bits(x: float) -> int:
    bits: int = struct.unpack("<I", struct.pack("<f", x))[0]
    return bits


def same_value(a: Any, b: Any) -> bool:
    """Equal, floats compared by their binary32 bits (so -0.0 differs from 0.0)."""
    if isinstance(a, float) or isinstance(b, float):
        return isinstance(a, float) and isinstance(b, float) and f32_bits(a) == f32_bits(b)
    if isinstance(a, bytes | bytearray):
        a = list(a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(same_value(x, y) for x, y in zip(a, b, strict=True))
    return bool(a == b)


def floats_of(value: Any) -> list[float]:
    if isinstance(value, list):
        return [x for item in value for x in floats_of(item)]
    return [value] if isinstance(value, float) else []


def test_vector_file_shape() -> None:
    names = [v["name"] for v in VECTORS]
    assert len(names) == len(set(names))
    for v in VECTORS:
        assert {"name", "type", "fields", "frame_hex"} <= v.keys()
        assert p.MsgType[v["type"]] == v["type_id"]
        for x in floats_of(list(v["fields"].values())):
            # Finite and exactly a binary32 value, so every reader gets the same bits.
            assert math.isfinite(x)
            assert struct.unpack("<f", struct.pack("<f", x))[0] == x


def test_vectors_cover_the_spec() -> None:
    assert {v["type_id"] for v in VECTORS} == set(PAYLOAD_SIZES)
    frames = [bytes.fromhex(v["frame_hex"]) for v in VECTORS]
    raws = [bytes.fromhex(v["raw_hex"]) for v in VECTORS]
    assert max(len(f) for f in frames) == p.MAX_FRAME  # the largest frame is in the vectors
    longest = {v["type"] for v, f in zip(VECTORS, frames, strict=True) if len(f) == p.MAX_FRAME}
    assert longest == {"SETTINGS"}
    sizes = {v["type"]: len(f) for v, f in zip(VECTORS, frames, strict=True)}
    assert sizes["SET_SETTINGS"] == 62 and sizes["PROFILE_DATA"] == sizes["GROUND_TRUTH"] == 60
    assert any(r[4:-2] and r[4:-2].count(0) == len(r[4:-2]) for r in raws), "all-zero payload"
    assert any(0 not in r for r in raws), "a frame that is a single COBS block"
    assert any(b"\x01\x01\x01" in f for f in frames), "runs of empty COBS blocks"


@pytest.mark.parametrize("vector", VECTORS, ids=lambda v: v["name"])
def test_python_encodes_fields_to_frame_hex(vector: dict[str, Any]) -> None:
    frame = p.encode(message_from_fields(vector), vector["seq"], vector["flags"])
    assert frame.hex() == vector["frame_hex"]


@pytest.mark.parametrize("vector", VECTORS, ids=lambda v: v["name"])
def test_python_decodes_frame_hex_to_fields(vector: dict[str, Any]) -> None:
    frame = p.decode(bytes.fromhex(vector["frame_hex"]))
    assert frame.type.name == vector["type"]
    assert (frame.seq, frame.flags) == (vector["seq"], vector["flags"])
    decoded = frame.msg._asdict()
    assert decoded.keys() == vector["fields"].keys()
    for name, value in vector["fields"].items():
        assert same_value(decoded[name], value), name


@pytest.mark.parametrize("vector", VECTORS, ids=lambda v: v["name"])
def test_frame_hex_is_the_reference_framing_of_raw_hex(vector: dict[str, Any]) -> None:
    raw = bytes.fromhex(vector["raw_hex"])
    payload = raw[4:-2]
    assert len(payload) == PAYLOAD_SIZES[vector["type_id"]]
    expected = ref_frame(vector["type_id"], vector["flags"], vector["seq"], payload)
    assert expected == raw_frame(raw)
    assert expected.hex() == vector["frame_hex"]


def raw_frame(raw: bytes) -> bytes:
    return ref_cobs_encode(raw) + b"\0"


# Payloads written out by hand from the spec's tables (little-endian, IEEE 754 binary32), not
# from any codec: 0.5 = 0x3F000000, -0.25 = 0xBE800000, 0.75 = 0x3F400000, 1000 = 0x03E8.
HAND_PAYLOADS = {
    "hello": "0200" + "3ebc2422",
    "event_settings_saved": "a0252600" + "08" + "00" + "0000",
    "set_sync": "01" + "efbe",
    "event_sync_edge": "505ba603" + "07" + "00" + "ffff",
    "set_duty": "03" + "0000003f" + "000080be",
    "set_telemetry": "f906" + "01",
    "set_watchdog": "f401",
    "ack": "0a00" + "09" + "00" + "e8030000",
    "ack_negative": "ffff" + "0d" + "00" + "ffffffff",
    "profile_data_partial": "00000200" + "00000000" * 2 + "0000003f" + "0000403f" + "00" * 32,
    "telemetry_idle": "00" * 48,
    "heartbeat_seq_max_retransmit": "",
}


@pytest.mark.parametrize("name", sorted(HAND_PAYLOADS))
def test_hand_built_frames(name: str) -> None:
    vector = BY_NAME[name]
    payload = bytes.fromhex(HAND_PAYLOADS[name])
    assert vector["raw_hex"][8:-4] == payload.hex()
    assert (
        ref_frame(vector["type_id"], vector["flags"], vector["seq"], payload).hex()
        == (vector["frame_hex"])
    )


def test_one_frame_fully_by_hand() -> None:
    # HEARTBEAT, flags RETRANSMIT, seq 65535: raw 02 01 ff ff + CRC 0x4397 (LE: 97 43);
    # no zero byte, so COBS is one block of code 7; then the delimiter.
    assert p.crc16_ccitt(bytes.fromhex("0201ffff")) == 0x4397
    assert BY_NAME["heartbeat_seq_max_retransmit"]["frame_hex"] == "070201ffff974300"
    # HEARTBEAT seq 2: raw 02 00 02 00 ca 0f -> blocks [02] [02] [ca 0f] -> 02 02 02 02 03 ca 0f 00
    assert p.crc16_ccitt(bytes.fromhex("02000200")) == 0x0FCA
    assert BY_NAME["heartbeat"]["frame_hex"] == "0202020203ca0f00"


def test_vector_file_is_up_to_date() -> None:
    path = VECTORS_PATH.with_name("make_vectors.py")
    loader = importlib.util.spec_from_file_location("make_vectors", path)
    assert loader is not None and loader.loader is not None
    module = importlib.util.module_from_spec(loader)
    loader.loader.exec_module(module)
    assert module.render(module.build()) == VECTORS_PATH.read_text(), (
        "protocol.json is stale: run .venv/bin/python tests/vectors/make_vectors.py"
    )
