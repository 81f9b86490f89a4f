"""Smoke test of benchmarks/bench_tracking.py: it runs and prints its table with every measure.

The goals (tracking >= 4x, rendering >= 2x real time, latency < 10 ms) depend on the machine and
are checked by running the benchmark itself (``--check``), not here.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

pytest.importorskip("cv2")  # the vision extra; ./dev test installs it, so this never skips

BENCH = Path(__file__).parents[1] / "benchmarks" / "bench_tracking.py"


def test_benchmark_runs_and_prints_its_table(capsys: pytest.CaptureFixture[str]) -> None:
    spec = importlib.util.spec_from_file_location("bench_tracking", BENCH)
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    sys.modules["bench_tracking"] = bench
    spec.loader.exec_module(bench)
    assert bench.main(["--seconds", "0.4", "--repeat", "1"]) == 0
    out = capsys.readouterr().out
    for name in ("tracking", "tracking \\+ decoding", "rendering"):
        m = re.search(rf"^{name} +([\d.]+)x +([\d.]+)x", out, re.MULTILINE)
        assert m and float(m[2]) > 0.5, out  # faster than half real time even on a busy machine
    for name in ("latency, real time", "latency, lockstep"):
        m = re.search(rf"^{name} +([\d.]+)ms +[\d.]+ms +< 10 ms +([\d.]+)ms", out, re.MULTILINE)
        assert m and 0 < float(m[1]) < 1000, out
        # the thread's CPU time per frame is part of its latency, never more (clock resolution)
        assert 0 < float(m[2]) <= float(m[1]) + 0.05, out
    assert re.search(r"load average [\d.]+ before, [\d.]+ after, on \d+ cores", out), out
