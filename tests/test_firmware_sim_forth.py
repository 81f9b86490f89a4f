"""The paper's ``forth`` run through the real firmware agrees with the virtual device's run.

Agreement, and why it is not bit-for-bit: both runs use the same physics code (the planar body,
the same parameters, 1 ms steps), but the firmware in simavr differs from the virtual device's
port of it in three measured ways: (1) its ticks fall on micros() of the emulated Timer0, a few
microseconds to milliseconds off the virtual device's exact 1 ms grid (boot takes ~3 ms), so the
profile starts at a slightly different physics step; (2) the duty reaches the physics one 1 ms
slice late (the harness averages the H-bridge output over a slice and the physics uses it over
the next), and the fast PWM gives (OCR+1)/256 where the virtual device uses OCR/255; (3) encoder
counts are quantised (1920 per turn) and the edges of a slice are spread evenly over it. At about
12 rad/s a 1-3 ms shift is 4-11 counts. So agreement means: the same profile end (revolutions
within 0.05 turn, 96 counts), the count trajectories aligned on the profile's first
non-zero duty within 25 counts (~5 deg) everywhere, and the final displacement within 1 %.
"""

from __future__ import annotations

import bisect
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent / "conformance"))
from backends import firmware_elf
from forth_run import run


def aligned(rows: list[dict[str, str]]) -> tuple[list[float], list[int]]:
    """(time since the first non-zero duty, enc0) of every row from then on."""
    start = next(i for i, r in enumerate(rows) if float(r["duty0"]) != 0.0)
    t0 = float(rows[start]["t_s"])
    return [float(r["t_s"]) - t0 for r in rows[start:]], [int(r["enc0"]) for r in rows[start:]]


def test_forth_through_the_firmware_agrees_with_the_virtual_device(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    elf = firmware_elf()
    real_dev, real_rows = run(f"sim://?firmware={elf}&lockstep=1", tmp_path / "fw.csv", monkeypatch)
    virt_dev, virt_rows = run("sim://?lockstep=1", tmp_path / "virtual.csv", monkeypatch)
    x_real, x_virt = real_dev.body.truth().x_m, virt_dev.body.truth().x_m
    assert x_virt > 0.1  # "forth": towards +x
    assert abs(x_real - x_virt) <= 0.01 * abs(x_virt), (x_real, x_virt)

    tr, cr = aligned(real_rows)
    tv, cv = aligned(virt_rows)
    assert abs(cr[-1] - cv[-1]) <= 96 and cr[-1] < -11 * 1920 + 200
    worst = 0
    for t, c in zip(tr, cr, strict=True):
        if t > tv[-1]:
            break
        k = min(bisect.bisect_left(tv, t), len(tv) - 1)
        j = max(0, k - 1)
        # linear interpolation of the virtual run's count at the firmware row's time
        ta, tb = tv[j], tv[k]
        cb = cv[k] if tb == ta else cv[j] + (cv[k] - cv[j]) * (t - ta) / (tb - ta)
        worst = max(worst, abs(c - round(cb)))
    print(f"forth: x firmware {x_real:.4f} m, virtual {x_virt:.4f} m; "
          f"worst count difference {worst}, final {cr[-1]} vs {cv[-1]}")  # fmt: skip
    assert worst <= 25
