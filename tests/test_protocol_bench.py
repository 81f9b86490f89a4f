"""Smoke test of benchmarks/bench_protocol.py: it runs, and the stream decoder beats the naive one.

The absolute goals (200,000 frames/s, < 5% of a core at 1785 Hz) depend on the machine and are
checked by running the benchmark itself (``--check``), not here.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path
from types import ModuleType

import pytest

BENCH = Path(__file__).parents[1] / "benchmarks" / "bench_protocol.py"


def load() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_protocol", BENCH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_benchmark_runs_and_prints_its_table(capsys: pytest.CaptureFixture[str]) -> None:
    bench = load()
    assert bench.main(["--frames", "4000", "--repeat", "2"]) == 0
    out = capsys.readouterr().out
    rows = {
        (m[1].strip(), m[2]): float(m[3].replace(",", ""))
        for m in re.finditer(r"^(.{40}) +(\S+) +([\d,]+) ", out, re.MULTILINE)
    }
    stream = [fps for (name, _), fps in rows.items() if name == "StreamDecoder, TELEMETRY"]
    assert len(stream) == len(bench.CHUNKS)
    naive = rows[("baseline: naive byte-at-a-time", "-")]
    assert min(stream) > naive, out
    assert "of a core at 1785 Hz" in out


def test_telemetry_stream_is_realistic() -> None:
    bench = load()
    frames = bench.telemetry_stream(500)
    assert {len(f) for f in frames} == {56}
    # Not all alike: zeros in varying places make COBS blocks of varying lengths.
    assert len({f[:12] for f in frames}) > 400
    assert len({f.count(b"\x01") for f in frames}) > 1
