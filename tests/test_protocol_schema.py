"""The schema hash and the message tables: Python definitions against docs/protocol.md.

The document is parsed here on its own (tables of section 4, error codes of section 5, the
telemetry flags and profile kinds, the line budget of section 6), so a change to either side that
the other does not follow fails.
"""

from __future__ import annotations

import re
import zlib
from pathlib import Path

import pytest

from eccbridge import protocol as p

DOC = (Path(__file__).parents[1] / "docs" / "protocol.md").read_text()
SIZES = {"u8": 1, "i8": 1, "u16": 2, "i16": 2, "u32": 4, "i32": 4, "f32": 4}
FIELD = re.compile(r"(\d+): (?:(\w+) `(\w+)`|(\d+) x \(([^)]*)\) as `(\w+)`|(\d+) x (\w+) `(\w+)`)")
ROW = re.compile(r"^\| (0x[0-9A-F]{2}) \| `(\w+)` \| (.*?) \| (\d+) \|$", re.MULTILINE)


def doc_messages() -> list[tuple[int, str, list[tuple[str, str]]]]:
    """(type, name, [(field, ftype)]) of every row of the message tables, checking offsets."""
    out = []
    for type_hex, name, payload, size in ROW.findall(DOC):
        fields: list[tuple[str, str]] = []
        offset = 0
        if payload != "(none)":
            for m in FIELD.finditer(payload):
                assert int(m[1]) == offset, f"{name}: offset of field {len(fields)}"
                if m[2]:
                    fields.append((m[3], m[2]))
                    offset += SIZES[m[2]]
                elif m[7]:  # an array of a scalar type: "12 x u8 `name`"
                    fields.append((m[9], f"{m[8]}[{m[7]}]"))
                    offset += int(m[7]) * SIZES[m[8]]
                else:
                    members = re.findall(r"(\w+) `(\w+)`", m[5])
                    element = ",".join(f"{fname}:{ftype}" for ftype, fname in members)
                    fields.append((m[6], f"({element})[{m[4]}]"))
                    offset += int(m[4]) * sum(SIZES[ftype] for ftype, _ in members)
            assert fields, f"{name}: no field parsed from {payload!r}"
        assert offset == int(size), f"{name}: fields add up to {offset}, table says {size}"
        out.append((int(type_hex, 16), name, fields))
    return sorted(out)


def doc_schema_text() -> str:
    lines = []
    for type_id, name, fields in doc_messages():
        lines.append(" ".join([f"0x{type_id:02X}", name, *(f"{f}:{t}" for f, t in fields)]) + "\n")
    return "".join(lines)


def test_doc_tables_parse_to_every_message() -> None:
    assert len(doc_messages()) == len(p.MESSAGES) == len(p.MsgType) >= 20


def test_python_definitions_match_the_doc_tables() -> None:
    assert [(s.type.value, s.name, list(s.fields)) for s in p.MESSAGES] == doc_messages()
    assert p.schema_text() == doc_schema_text()


def test_schema_hash_everywhere_equal() -> None:
    section7 = re.search(r"hashes to \*\*`0x([0-9A-F]{8})`\*\*", DOC)
    assert section7 is not None, "section 7 must state the hash"
    assert int(section7[1], 16) == p.SCHEMA_HASH
    assert zlib.crc32(doc_schema_text().encode("ascii")) == p.SCHEMA_HASH
    assert p.schema_hash() == p.SCHEMA_HASH
    assert f"Protocol version: **{p.PROTOCOL_VERSION}**" in DOC
    assert f"## 7. Schema hash of version {p.PROTOCOL_VERSION}" in DOC


def test_schema_text_format() -> None:
    text = p.schema_text()
    assert text.endswith("\n") and text.count("\n") == len(p.MESSAGES)
    assert "0x02 HEARTBEAT\n" in text and "\n0x0A RESET_ENCODERS mask:u8\n" in text
    spelled = re.search(r"`(0x0D PROFILE_DATA [^`]*)`", DOC)
    assert spelled is not None and spelled[1] + "\n" in text


def table_rows(header: str) -> list[tuple[int, str]]:
    """(number, name) rows of the markdown table right under a line containing ``header``."""
    start = DOC.index(header)
    rows: list[tuple[int, str]] = []
    for line in DOC[start:].splitlines()[1:]:
        if rows and not line.strip().startswith("|"):
            break
        m = re.match(r"\s*\|\s*(\d+)\s*\|\s*`(\w+)`", line)
        if m:
            rows.append((int(m[1]), m[2]))
    assert rows, header
    return rows


def test_error_codes_match() -> None:
    rows = table_rows("## 5. Error codes")
    assert rows == [(e.value, e.name) for e in p.ErrorCode]


def test_telemetry_flags_match() -> None:
    rows = table_rows("- `TELEMETRY.flags`:")
    assert rows == [(f.value.bit_length() - 1, f.name) for f in p.TelemetryFlag]


def test_profile_kinds_match() -> None:
    rows = table_rows("`PROFILE_BEGIN.kind`:")
    assert rows == [(k.value, k.name) for k in p.ProfileKind]


def test_event_codes_match() -> None:
    line = next(ln for ln in DOC.splitlines() if ln.startswith("- `EVENT.event`"))
    line += DOC.split(line, 1)[1].split("\n- ", 1)[0]
    found = re.findall(r"(\d+) `(\w+)`", line)
    assert [(int(n), name) for n, name in found] == [(e.value, e.name) for e in p.EventCode]


def test_options_and_capabilities_match() -> None:
    assert "`options` bit 0 `REPEAT`" in DOC and "Bit 1 `HOLD`" in DOC
    assert (p.ProfileOption.REPEAT, p.ProfileOption.HOLD) == (1, 2)
    caps = re.search(r"`capabilities` bits: (.*?)\.\n", DOC, re.DOTALL)
    assert caps is not None
    bits = [int(b) for b in re.findall(r"(\d+) [a-z]", caps[1])]
    assert bits == list(range(len(p.Capability)))
    assert "bit 0 `RETRANSMIT`" in DOC and p.HeaderFlag.RETRANSMIT.value == 1


@pytest.mark.parametrize(
    ("name", "payload", "raw", "wire"),
    re.findall(r"^\| `(\w+)`[^|]*\| +(\d+) \| +(\d+) \| +(\d+) \|$", DOC, re.MULTILINE),
)
def test_line_budget_table(name: str, payload: str, raw: str, wire: str) -> None:
    spec = p.spec_of(name)
    assert (spec.size, spec.size + p.MIN_RAW, p.wire_size(spec.size)) == (
        int(payload),
        int(raw),
        int(wire),
    )


def test_line_budget_rates() -> None:
    rows = re.findall(r"^\| (\d+) \| (\d+) \| (\d+) Hz \| (\d+) Hz \|$", DOC, re.MULTILINE)
    assert len(rows) == 3
    tel = p.wire_size(p.spec_of("TELEMETRY").size)
    gt = p.wire_size(p.spec_of("GROUND_TRUTH").size)
    for baud, bytes_s, tel_hz, both_hz in rows:
        assert int(baud) // 10 == int(bytes_s)
        assert int(bytes_s) // tel == int(tel_hz)
        assert int(bytes_s) // (tel + gt) == int(both_hz)


def test_size_limits_match_the_doc() -> None:
    assert (p.MAX_PAYLOAD, p.MAX_RAW, p.MAX_FRAME) == (56, 62, 64)
    assert re.search(r"largest frame on the\s+wire, delimiter included, is \*\*64 bytes", DOC)
    assert re.search(r"a payload is at most 56 bytes", DOC)
    largest = max(p.MESSAGES, key=lambda s: s.size)
    assert largest.size == p.MAX_PAYLOAD and f"the largest of this version, `{largest.name}`" in DOC
    to_device = max((s for s in p.MESSAGES if s.type < 0x40), key=lambda s: s.size)
    assert f"the largest host-to-device one, `{to_device.name}`, {to_device.size}" in DOC
