"""The C++ codec of the firmware, built with the host's g++ (and avr-g++) and checked from here.

The C++ programs live in tests/cpp/; these tests build them into a temporary directory, feed them
the golden vectors and random streams, and compare what they print with the Python codec and the
reference model of ``protocol_reference``.
"""

from __future__ import annotations

import json
import random
import re
import struct
import subprocess
from pathlib import Path

import pytest
from golden_vectors import message_from_json, scalar_values
from protocol_reference import PAYLOAD_SIZES, ref_decode_stream, ref_frame
from sketch_sources import CODEC, SKETCH
from toolcheck import require_tool

from eccbridge import protocol as p

CPP = Path(__file__).parent / "cpp"
VECTORS = json.loads((Path(__file__).parent / "vectors" / "protocol.json").read_text())
WARNINGS = ["-Wall", "-Wextra", "-Werror"]
FUZZ_INPUTS = 1_000_000
FUZZ_MAX_SECONDS = 60
SIZES_ARG = ",".join(f"{t:02x}:{n}" for t, n in sorted(PAYLOAD_SIZES.items()))
"""The reference payload sizes for the fuzzer's own model of the decoder."""


def build(out: Path, sources: list[Path], extra: list[str]) -> Path:
    gxx = require_tool("g++")
    cmd = [gxx, "-std=c++11", *WARNINGS, *extra, f"-I{SKETCH}", f"-I{CPP}"]
    cmd += [str(s) for s in sources] + ["-o", str(out)]
    result = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert result.returncode == 0, f"{' '.join(cmd)}\n{result.stderr}"
    return out


@pytest.fixture(scope="module")
def vectors_bin(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cpp") / "test_vectors"
    return build(out, [CPP / "test_vectors.cpp", *CODEC], ["-O1"])


def run(cmd: list[str], timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)


def value_token(code: str, value: float) -> str:
    """A field value for the C++ side: decimal, or a float's binary32 bits (exact, no parsing)."""
    if code == "f":
        bits: int = struct.unpack("<I", struct.pack("<f", value))[0]
        return f"f{bits:08x}"
    return str(int(value))


def vector_lines() -> str:
    lines = []
    for v in VECTORS:
        values = scalar_values(message_from_json(v["type"], v["fields"]))
        tokens = [value_token("f" if wtype == "f32" else "i", x) for wtype, x in values]
        head = (
            f"V {v['name']} {v['type_id']} {v['seq']} {v['flags']} {v['frame_hex']} {len(tokens)}"
        )
        lines.append(" ".join([head, *tokens]))
    return "\n".join(lines) + "\n"


def test_cpp_constants_match_python(vectors_bin: Path) -> None:
    result = run([str(vectors_bin), "constants"])
    assert result.returncode == 0, result.stderr
    out = result.stdout.splitlines()
    assert f"PROTOCOL_VERSION {p.PROTOCOL_VERSION}" in out
    assert f"SCHEMA_HASH {p.SCHEMA_HASH:08x}" in out
    assert "CRC_CHECK 29b1" in out
    assert f"MAX_FRAME {p.MAX_FRAME} {p.MAX_ENCODED} {p.MAX_RAW} {p.MAX_PAYLOAD}" in out
    sizes = {int(t): int(s) for _, t, s in (ln.split() for ln in out if ln.startswith("PL "))}
    assert sizes == {s.type.value: s.size for s in p.MESSAGES} == PAYLOAD_SIZES


def test_cpp_golden_vectors(vectors_bin: Path, tmp_path: Path) -> None:
    path = tmp_path / "vectors.txt"
    path.write_text(vector_lines())
    result = run([str(vectors_bin), "vectors", str(path)])
    failed = [ln for ln in result.stdout.splitlines() if ln.startswith("FAIL")]
    assert failed == [], "\n".join(failed)
    passed = {ln.split()[1] for ln in result.stdout.splitlines() if ln.startswith("PASS")}
    assert passed == {v["name"] for v in VECTORS}
    assert result.returncode == 0, result.stdout + result.stderr


def test_cpp_vector_check_can_fail(vectors_bin: Path, tmp_path: Path) -> None:
    lines = vector_lines().splitlines()
    telemetry = next(ln for ln in lines if ln.startswith("V telemetry "))
    parts = telemetry.split()
    parts[-1] = str(int(parts[-1]) + 1)  # rx_overflows off by one
    path = tmp_path / "bad.txt"
    path.write_text(" ".join(parts) + "\n")
    result = run([str(vectors_bin), "vectors", str(path)])
    assert result.returncode == 1 and "FAIL telemetry" in result.stdout


def random_stream(seed: int, pieces: int) -> bytes:
    rng = random.Random(seed)
    out = []
    types = sorted(PAYLOAD_SIZES)
    for _ in range(pieces):
        r = rng.random()
        if r < 0.55:
            t = rng.choice(types)
            frame = bytearray(
                ref_frame(
                    t, rng.randrange(256), rng.randrange(65536), rng.randbytes(PAYLOAD_SIZES[t])
                )
            )
            for _ in range(rng.choice([0, 0, 1, 2])):
                frame[rng.randrange(len(frame))] ^= 1 << rng.randrange(8)
            out.append(bytes(frame))
        elif r < 0.65:
            t = rng.randrange(256)
            out.append(ref_frame(t, 0, rng.randrange(65536), rng.randbytes(rng.randrange(57))))
        elif r < 0.9:
            out.append(rng.randbytes(rng.randrange(90)))
        else:
            out.append(bytes(rng.randrange(1, 256) for _ in range(rng.randrange(50, 200))))
    return b"".join(out)


def test_cpp_and_python_decode_the_same_stream(vectors_bin: Path, tmp_path: Path) -> None:
    data = random_stream(7, 4000) + b"".join(bytes.fromhex(v["frame_hex"]) for v in VECTORS)
    path = tmp_path / "stream.hex"
    path.write_text(data.hex())
    result = run([str(vectors_bin), "stream", str(path)])
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    cpp_frames = [
        (int(t), int(s), int(f), bytes.fromhex(h[0]) if h else b"")
        for _, t, s, f, *h in (ln.split(" ") for ln in lines if ln.startswith("F "))
    ]
    ok, crc, cobs, length, unknown = (int(x) for x in lines[-2].split()[1:])
    assert lines[-1] == "M 0 0", "typed re-encoding or proto_is_estop_frame disagreed"

    expected, counts = ref_decode_stream(data)
    assert cpp_frames == expected
    assert (crc, cobs, length, unknown) == (
        counts["crc"],
        counts["cobs"],
        counts["length"],
        counts["unknown_type"],
    )
    dec = p.StreamDecoder()
    frames = [f for i in range(0, len(data), 333) for f in dec.feed(data[i : i + 333])]
    assert [(f.type, f.seq, f.flags) for f in frames] == [e[:3] for e in expected]
    assert (dec.stats.ok, dec.stats.crc, dec.stats.cobs, dec.stats.length) == (
        ok,
        crc,
        cobs,
        length,
    )
    assert dec.stats.unknown_type == unknown
    assert ok > 500 and min(crc, cobs, length, unknown) > 0


def test_cpp_fuzz_decoder_with_sanitizers(tmp_path: Path) -> None:
    exe = build(
        tmp_path / "fuzz_decoder",
        [CPP / "fuzz_decoder.cpp", *CODEC],
        ["-O1", "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all"],
    )
    result = run(
        [str(exe), str(FUZZ_INPUTS), "1", str(FUZZ_MAX_SECONDS), SIZES_ARG],
        timeout=FUZZ_MAX_SECONDS + 30,
    )
    print(result.stdout)
    assert result.returncode == 0, result.stdout + result.stderr
    m = re.search(
        r"inputs (\d+) .* ok (\d+) crc (\d+) cobs (\d+) length (\d+) unknown_type (\d+)"
        r" seconds ([\d.]+) failures 0",
        result.stdout,
    )
    assert m is not None, result.stdout
    inputs, *causes = (int(x) for x in m.groups()[:-1])
    assert inputs >= 1_000_000
    assert all(c > 1000 for c in causes), "every outcome must be exercised"


@pytest.mark.parametrize("std", ["-std=c++11", "-std=c++17"])
@pytest.mark.parametrize("source", CODEC, ids=lambda path: path.name)
def test_codec_compiles_strictly_on_the_host(std: str, source: Path, tmp_path: Path) -> None:
    gxx = require_tool("g++")
    cmd = [gxx, std, "-pedantic", *WARNINGS, "-Wconversion", "-Wshadow", "-c", str(source)]
    result = run([*cmd, "-o", str(tmp_path / "codec.o")])
    assert result.returncode == 0, result.stderr


@pytest.mark.parametrize("mcu", ["atmega328p", "atmega2560"])
def test_codec_compiles_with_avr_gcc(mcu: str, tmp_path: Path) -> None:
    avr_gxx = require_tool("avr-g++")
    avr_size = require_tool("avr-size")
    total = 0
    for source in CODEC:
        obj = tmp_path / f"{source.stem}.o"
        cmd = [
            avr_gxx,
            f"-mmcu={mcu}",
            "-std=gnu++11",
            "-Os",
            *WARNINGS,
            "-c",
            str(source),
            "-o",
            str(obj),
        ]
        result = run(cmd)
        assert result.returncode == 0, result.stderr
        # The codec keeps no state of its own: no initialised or zeroed RAM (all buffers are the
        # caller's), so its SRAM cost on the Uno is the ProtoDecoder the firmware declares.
        sizes = run([avr_size, str(obj)]).stdout.splitlines()[1].split()
        text, data, bss = (int(x) for x in sizes[:3])
        print(f"{mcu}: {obj.name} text {text} data {data} bss {bss}")
        assert data == 0 and bss == 0
        total += text
    assert total < 8192


def test_require_tool_skips_or_fails(monkeypatch: pytest.MonkeyPatch) -> None:
    import toolcheck

    monkeypatch.setattr("shutil.which", lambda name: None)
    monkeypatch.delenv(toolcheck.REQUIRE_ENV, raising=False)
    with pytest.raises(pytest.skip.Exception, match="no-such-tool not found"):
        toolcheck.require_tool("no-such-tool")
    monkeypatch.setenv(toolcheck.REQUIRE_ENV, "1")
    with pytest.raises(pytest.fail.Exception, match="no-such-tool"):
        toolcheck.require_tool("no-such-tool")
    monkeypatch.setattr("shutil.which", lambda name: f"/usr/bin/{name}")
    assert toolcheck.require_tool("g++") == "/usr/bin/g++"
