"""The Python stream decoder: chunking, resynchronisation, drop counters and fuzzing.

The fuzz tests compare the decoder with the naive model of ``protocol_reference`` on the same
bytes: it must accept exactly the frames the model accepts (so never one with a bad CRC), count
the same drops per cause, and never raise.
"""

from __future__ import annotations

import math
import random
from collections import Counter
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from protocol_reference import (
    PAYLOAD_SIZES,
    ref_classify,
    ref_cobs_encode,
    ref_decode_stream,
    ref_frame,
)

from eccbridge import protocol as p
from eccbridge.protocol.framing import decode_segment


def telemetry(k: int) -> p.Telemetry:
    return p.Telemetry(
        560 * k, k, 3 * k, -2 * k, 0.5 * k, -1.0, 2.0, 0.0, k, -k, 0, 2, 1, 400, 0, 0, 0
    )


def sample_stream() -> tuple[bytes, list[p.Message]]:
    msgs: list[p.Message] = [
        p.Hello(1, p.SCHEMA_HASH),
        p.Heartbeat(),
        telemetry(1),
        p.profile_data(0, 0, [(0.0, 1.0)] * 6),
        p.Estop(),
        telemetry(2),
        p.Ack(7, 3, 0, -5),
    ]
    return b"".join(p.encode(m, i) for i, m in enumerate(msgs)), msgs


def feed_all(dec: p.StreamDecoder, data: bytes, cuts: list[int]) -> list[p.Frame]:
    out: list[p.Frame] = []
    start = 0
    for cut in [*sorted(cuts), len(data)]:
        out += dec.feed(data[start:cut])
        start = cut
    return out


def test_whole_stream_at_once() -> None:
    data, msgs = sample_stream()
    dec = p.StreamDecoder()
    frames = dec.feed(data)
    assert [f.msg for f in frames] == msgs
    assert [f.seq for f in frames] == list(range(len(msgs)))
    assert dec.stats == p.DecoderStats(ok=len(msgs))


def test_split_at_every_position() -> None:
    data, msgs = sample_stream()
    for cut in range(len(data) + 1):
        dec = p.StreamDecoder()
        frames = feed_all(dec, data, [cut])
        assert [f.msg for f in frames] == msgs, cut
        assert dec.stats.dropped == 0


def test_split_at_every_pair_of_positions_of_one_frame() -> None:
    frame = p.encode(telemetry(5), 9)
    for i in range(len(frame) + 1):
        for j in range(i, len(frame) + 1):
            dec = p.StreamDecoder()
            assert [f.msg for f in feed_all(dec, frame, [i, j])] == [telemetry(5)]


def test_byte_by_byte() -> None:
    data, msgs = sample_stream()
    dec = p.StreamDecoder()
    frames = [f for b in data for f in dec.feed(bytes([b]))]
    assert [f.msg for f in frames] == msgs


def test_accepts_bytearray_and_memoryview() -> None:
    data, msgs = sample_stream()
    half = len(data) // 2
    dec = p.StreamDecoder()
    frames = dec.feed(bytearray(data[:half])) + dec.feed(memoryview(data)[half:])
    assert [f.msg for f in frames] == msgs


def test_resync_after_garbage() -> None:
    good = p.encode(p.SetWatchdog(500), 42)
    dec = p.StreamDecoder()
    # Garbage without a delimiter swallows the next frame; the one after it is found.
    frames = dec.feed(b"\x13\x37\x99" + good + good)
    assert [f.seq for f in frames] == [42]
    assert dec.stats.dropped == 1
    # A lone delimiter before a frame resynchronises (the host does this after opening a port).
    frames = dec.feed(b"\x13\x37\x99\x00" + good)
    assert [f.seq for f in frames] == [42]


def test_empty_frames_are_silent() -> None:
    dec = p.StreamDecoder()
    assert dec.feed(b"\0\0\0" + p.encode(p.Stop(), 1) + b"\0\0") != []
    assert dec.stats == p.DecoderStats(ok=1)


def test_counts_each_cause() -> None:
    good = p.encode(p.SetWatchdog(500), 42)
    raw = bytearray(p.cobs_decode(good[:-1]))
    raw[-1] ^= 0x01
    cases = {
        "crc": p.cobs_encode(raw) + b"\0",
        "cobs": b"\x09\x01\x02\x00",
        "length": b"\x03\x01\x02\x00",  # decodes to 2 bytes
        "unknown_type": p.encode_raw(0x3F, 1, 0, b""),
    }
    wrong_size = p.encode_raw(p.MsgType.SET_WATCHDOG, 1, 0, b"\x01")
    for cause, frame in cases.items():
        dec = p.StreamDecoder()
        assert dec.feed(frame + good) != []
        assert dec.stats.count(p.DropCause(cause)) == 1, cause
        assert dec.stats.dropped == 1 and dec.stats.ok == 1
    dec = p.StreamDecoder()
    dec.feed(wrong_size)
    assert dec.stats.length == 1 and dec.stats.dropped == 1


def test_overlong_run_is_one_length_drop_and_bounded() -> None:
    good = p.encode(p.Heartbeat(), 1)
    dec = p.StreamDecoder()
    assert dec.feed(b"\x01" * 63) == []
    assert dec.stats.length == 0  # 63 bytes may still be a frame
    assert dec.feed(b"\x01") == []
    assert dec.stats.length == 1
    for _ in range(100):
        assert dec.feed(b"\x55" * 1000) == []
    assert dec.stats.length == 1
    assert len(dec._tail) == 0
    assert [f.seq for f in dec.feed(b"\x55\x00" + good)] == [1]
    assert dec.stats.length == 1 and dec.stats.dropped == 1
    # A 64-byte frame arriving whole in one chunk counts the same way.
    dec = p.StreamDecoder()
    assert [f.seq for f in dec.feed(b"\x02" * 64 + b"\x00" + good)] == [1]
    assert dec.stats.length == 1


@pytest.mark.parametrize("raw_len", range(72))
def test_length_boundaries(raw_len: int) -> None:
    # Raw frames of every length around the limits, with a correct CRC over what precedes it.
    rng = random.Random(raw_len)
    head = bytes([p.MsgType.SET_WATCHDOG]) + rng.randbytes(max(0, raw_len - 3))
    crc = p.crc16_ccitt(head)
    raw = (head + bytes([crc & 0xFF, crc >> 8]))[:raw_len]
    data = ref_cobs_encode(raw) + b"\0" if raw else b""
    check_against_reference(data, [])
    dec = p.StreamDecoder()
    dec.feed(data)
    expect_ok = raw_len == p.MIN_RAW + 2
    assert dec.stats.ok == int(expect_ok)
    if raw_len and not expect_ok:
        assert dec.stats.length == 1, dec.stats


def test_largest_frames_pass() -> None:
    big: list[p.Message] = [
        p.profile_data(1, 0, [(1.5, -2.5)] * 6),
        p.GroundTruth(1, 1.25, 1.25, 1.25, 1.25, 1.25, 1.25, 1.25, 1.25, 1.25, 1.25, 1.25, 1, 0, 0),
    ]
    data = b"".join(p.encode(m, 0xFFFF) for m in big)
    assert max(len(p.encode(m, 0)) for m in big) == 60
    assert [f.msg for f in p.StreamDecoder().feed(data)] == big


def test_reset_drops_a_partial_frame() -> None:
    frame = p.encode(p.Stop(), 3)
    dec = p.StreamDecoder()
    dec.feed(frame[:4])
    dec.reset()
    assert [f.seq for f in dec.feed(frame)] == [3]


# ---------------------------------------------------------------------------------------------
# Fuzzing against the reference model


def same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    return bool(a == b)


def check_against_reference(data: bytes, cuts: list[int]) -> list[p.Frame]:
    dec = p.StreamDecoder()
    frames = feed_all(dec, data, cuts)
    expected, counts = ref_decode_stream(data)
    assert [(f.type, f.seq, f.flags) for f in frames] == [(t, s, fl) for t, s, fl, _ in expected]
    for frame, (type_id, _, _, payload) in zip(frames, expected, strict=True):
        assert same(frame.msg, p.SPEC_BY_TYPE[type_id].unpack(payload, 0))
    got = {c.value: dec.stats.count(c) for c in p.DropCause}
    assert got == {c.value: counts[c.value] for c in p.DropCause}
    assert dec.stats.ok == len(expected)
    # The single-segment decoder reaches the same verdict as the model on every segment.
    for segment in data.split(b"\0")[:-1]:
        if segment:
            verdict = decode_segment(segment)
            model = ref_classify(segment)
            if isinstance(model, str):
                assert verdict == model
            else:
                assert isinstance(verdict, p.Frame)
                assert (verdict.type, verdict.seq, verdict.flags) == model[:3]
    return frames


def valid_frame(draw: st.DrawFn) -> bytes:
    type_id = draw(st.sampled_from(sorted(PAYLOAD_SIZES)))
    payload = draw(st.binary(min_size=PAYLOAD_SIZES[type_id], max_size=PAYLOAD_SIZES[type_id]))
    return ref_frame(type_id, draw(st.integers(0, 255)), draw(st.integers(0, 0xFFFF)), payload)


valid_frames = st.composite(valid_frame)()


@st.composite
def mutated_frame(draw: st.DrawFn) -> bytes:
    frame = bytearray(valid_frame(draw))
    for _ in range(draw(st.integers(0, 3))):
        op = draw(st.sampled_from(["flip", "insert", "delete", "replace"]))
        i = draw(st.integers(0, len(frame) - 1)) if frame else 0
        if op == "flip" and frame:
            frame[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "insert":
            frame.insert(i, draw(st.integers(0, 255)))
        elif op == "delete" and frame:
            del frame[i]
        elif frame:
            frame[i] = draw(st.integers(0, 255))
    return bytes(frame)


@st.composite
def stream_and_cuts(draw: st.DrawFn, pieces: st.SearchStrategy[bytes]) -> tuple[bytes, list[int]]:
    data = b"".join(draw(st.lists(pieces, max_size=12)))
    cuts = draw(st.lists(st.integers(0, len(data)), max_size=6))
    return data, cuts


FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
garbage = st.binary(max_size=80) | st.binary(max_size=300).map(lambda b: b.replace(b"\0", b"\1"))
# Short segments, each closed by a delimiter: random zero-free bytes and valid COBS of short raw
# frames, for the decoded-length boundaries (a raw frame under 6 bytes is a length drop).
short_segment = st.binary(min_size=1, max_size=12).map(
    lambda b: b.replace(b"\0", b"\1")
) | st.binary(max_size=12).map(ref_cobs_encode)
short_segments = st.lists(short_segment, max_size=20).map(
    lambda segments: b"".join(s + b"\0" for s in segments)
)


@FUZZ
@given(stream_and_cuts(st.binary(max_size=200) | short_segments))
def test_fuzz_random_bytes(case: tuple[bytes, list[int]]) -> None:
    check_against_reference(*case)


@FUZZ
@given(stream_and_cuts(mutated_frame() | garbage | st.just(b"\0")))
def test_fuzz_mutated_frames(case: tuple[bytes, list[int]]) -> None:
    check_against_reference(*case)


def code_positions(encoded: bytes) -> set[int]:
    positions, i = set(), 0
    while i < len(encoded):
        positions.add(i)
        i += encoded[i]
    return positions


@FUZZ
@given(valid_frames, st.data())
def test_fuzz_bit_flip_in_data_is_a_crc_drop(frame: bytes, data: st.DataObject) -> None:
    # CRC-16 detects every single-bit error of the raw frame: a flip of a byte that COBS carries
    # through unchanged (not a code byte, and not turning into a delimiter) must be dropped as crc.
    codes = code_positions(frame[:-1])
    candidates = [i for i in range(len(frame) - 1) if i not in codes]
    i = data.draw(st.sampled_from(candidates))
    bit = 1 << data.draw(st.integers(0, 7))
    if frame[i] ^ bit == 0:
        return
    bad = bytearray(frame)
    bad[i] ^= bit
    dec = p.StreamDecoder()
    assert dec.feed(bytes(bad)) == []
    assert dec.stats == p.DecoderStats(crc=1)


@FUZZ
@given(garbage, garbage, st.lists(st.integers(0, 400), max_size=4), st.data())
def test_fuzz_frame_in_garbage_found_after_delimiter(
    before: bytes, after: bytes, cuts: list[int], data: st.DataObject
) -> None:
    frame = data.draw(valid_frames)
    stream = before + b"\0" + frame + after
    frames = check_against_reference(stream, [min(c, len(stream)) for c in cuts])
    expected, _ = ref_decode_stream(frame)
    assert expected and expected[0][:3] in [(f.type, f.seq, f.flags) for f in frames]


def test_long_random_stream_deterministic() -> None:
    rng = random.Random(1234)
    pieces: list[bytes] = []
    for _ in range(3000):
        kind = rng.random()
        if kind < 0.5:
            type_id = rng.choice(sorted(PAYLOAD_SIZES))
            payload = rng.randbytes(PAYLOAD_SIZES[type_id])
            frame = bytearray(ref_frame(type_id, rng.randrange(256), rng.randrange(65536), payload))
            if kind < 0.25:
                frame[rng.randrange(len(frame))] = rng.randrange(256)
            pieces.append(bytes(frame))
        elif kind < 0.6:
            # A good CRC over an unknown type or over a payload of the wrong size.
            type_id = rng.randrange(256) if kind < 0.55 else rng.choice(sorted(PAYLOAD_SIZES))
            pieces.append(
                ref_frame(type_id, 0, rng.randrange(65536), rng.randbytes(rng.randrange(57)))
            )
        else:
            pieces.append(rng.randbytes(rng.randrange(100)))
    data = b"".join(pieces)
    frames = check_against_reference(data, [rng.randrange(len(data)) for _ in range(200)])
    counts = Counter(f.type for f in frames)
    assert len(frames) > 250 and len(counts) == len(PAYLOAD_SIZES)
    dec = p.StreamDecoder()
    feed_all(dec, data, list(range(0, len(data), 97)))
    assert all(dec.stats.count(c) > 0 for c in p.DropCause)
