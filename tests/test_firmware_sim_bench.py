"""The cycle measurements of ``benchmarks/bench_firmware.py`` are sane and deterministic."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

sys.path.insert(0, str(Path(__file__).parent / "conformance"))
from backends import firmware_elf

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_firmware.py"


def load_bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_firmware", BENCH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["bench_firmware"] = module
    spec.loader.exec_module(module)
    return module


def test_cycle_measurements_are_deterministic_and_plausible(tmp_path: Path) -> None:
    firmware_elf()  # skips (or fails in CI) without the tools
    from eccbridge.firmware import build

    bench = load_bench()
    elf = build(
        "uno", flags=["-DECCB_TICK_PIN=1"], build_dir=tmp_path / "tick", toolchain="offline"
    ).elf
    a = bench.measure(elf, 115200, "a", 0.2, warmup=0.3)
    b = bench.measure(elf, 115200, "b", 0.2, warmup=0.3)
    assert a.tel_hz == 142 and a.frames in (28, 29, 30)
    assert (a.tick_mean, a.tick_max, a.isr_share, a.latency) == (
        b.tick_mean, b.tick_max, b.isr_share, b.latency,
    )  # fmt: skip
    assert 2000 < a.tick_mean < a.tick_max < 16000  # 125 us .. 1 ms per tick
    assert 0.1 < a.tick_share < 1.0 and 0.0 < a.isr_outside_share < a.isr_share < 0.5
    assert a.edges_per_s > 5000  # both wheels flat out
    names = [name for name, _mean, _worst in a.latency]
    assert names == ["INT0", "INT1", "PCINT2", "USART_RX"]
    assert all(0 < worst < 1000 for _name, _mean, worst in a.latency)
