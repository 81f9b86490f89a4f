"""The files generated from the protocol's one table are up to date, and their checks can fail.

``python -m eccbridge.protocol.codegen`` writes the sketch's ``protocol_defs.h``,
``protocol_messages.cpp`` and ``config_defaults.h`` and the Python port's ``protocol_defs.py``
and ``config_defaults.py`` from ``src/eccbridge/protocol/`` (table.py, messages.py,
firmware_options.py). They are committed (arduino-cli runs no generator), so a change to the
table without regenerating fails here.
"""

from __future__ import annotations

import shutil
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from sketch_sources import ROOT, SKETCH
from toolcheck import require_tool

from eccbridge import protocol as p
from eccbridge.protocol import codegen
from eccbridge.protocol.firmware_options import OPTIONS
from eccbridge.protocol.table import ENUMS, LIMITS
from sim_backend.device.firmware import config_defaults, protocol_defs

REGENERATE = f"run `.venv/bin/{codegen.COMMAND}` in the repository root and commit the result"


@pytest.mark.parametrize("rel", list(codegen.GENERATED), ids=lambda rel: rel.name)
def test_generated_file_is_up_to_date(rel: Path) -> None:
    path = ROOT / rel
    assert path.is_file(), f"{rel} is missing: {REGENERATE}"
    assert path.read_text() == codegen.GENERATED[rel](), f"{rel} is stale: {REGENERATE}"


def test_check_mode_reports_a_stale_file(tmp_path: Path) -> None:
    for rel in codegen.GENERATED:
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / rel, tmp_path / rel)
    cmd = [sys.executable, "-m", "eccbridge.protocol.codegen", "--check", str(tmp_path)]
    assert subprocess.run(cmd, capture_output=True, check=False).returncode == 0
    header = tmp_path / codegen.SKETCH / "protocol_defs.h"
    header.write_text(header.read_text().replace("PL_TELEMETRY = 48", "PL_TELEMETRY = 47"))
    result = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert result.returncode == 1 and "stale: firmware/arduino/eccbridge/protocol_defs.h" in (
        result.stderr
    )
    # Without --check it rewrites the file, after which the tree is fresh again.
    write = subprocess.run([*cmd[:3], str(tmp_path)], capture_output=True, text=True, check=False)
    assert write.returncode == 0 and "wrote firmware/arduino/eccbridge/protocol_defs.h" in (
        write.stdout
    )
    assert codegen.stale(tmp_path) == []


def test_port_constants_are_the_table() -> None:
    """The port's generated names carry the host codec's values (the table is one)."""
    for e in ENUMS:
        for name, value in e.members():
            assert getattr(protocol_defs, name) == value, name
    for lim in LIMITS:
        assert getattr(protocol_defs, lim.name) == lim.value, lim.name
    for spec in p.MESSAGES:
        assert getattr(protocol_defs, f"PL_{spec.name}") == spec.size
    assert protocol_defs.E_OUT_OF_RANGE == p.ErrorCode.E_OUT_OF_RANGE
    assert protocol_defs.SCHEMA_HASH == p.SCHEMA_HASH == p.schema_hash()
    for o in OPTIONS:
        value = getattr(config_defaults, o.name)
        assert value == (f32(o.value) if o.ctype == "f32" else o.value), o.name


def f32(x: float) -> float:
    value: float = struct.unpack("<f", struct.pack("<f", x))[0]
    return value


def compile_header(tmp_path: Path, text: str) -> subprocess.CompletedProcess[str]:
    gxx = require_tool("g++")
    (tmp_path / "protocol_defs.h").write_text(text)
    src = tmp_path / "use.cpp"
    src.write_text('#include "protocol_defs.h"\nint main() { return PL_TELEMETRY; }\n')
    cmd = [gxx, "-std=c++11", "-fsyntax-only", "-Wall", "-Wextra", "-Werror", str(src)]
    return subprocess.run(cmd, capture_output=True, text=True, check=False)


def test_layout_asserts_catch_a_hand_edited_header(tmp_path: Path) -> None:
    """The generated static_asserts hold, and fail when a struct member or offset is wrong."""
    text = (SKETCH / "protocol_defs.h").read_text()
    assert compile_header(tmp_path, text).returncode == 0
    cases = {
        "uint32_t t_us;": ("uint16_t t_us;", "MsgTelemetry::t_us is not u32"),
        "int16_t duty0_q15;": ("uint16_t duty0_q15;", "MsgTelemetry::duty0_q15 is not i16"),
        "    float x_m;": ("    int32_t x_m;", "MsgGroundTruth::x_m is not f32"),
        "OFF_TELEMETRY_FLAGS = 36;": ("OFF_TELEMETRY_FLAGS = 37;", "TELEMETRY.flags"),
        "PL_EVENT = 8;": ("PL_EVENT = 9;", "EVENT: payload size"),
    }
    for old, (new, message) in cases.items():
        assert text.count(old) >= 1, old
        result = compile_header(tmp_path, text.replace(old, new, 1))
        assert result.returncode != 0 and message in result.stderr, (old, result.stderr)
