"""Benchmark of the planar model: simulated seconds per wall second, and the sweep's scaling.

Run ``python benchmarks/bench_planar.py`` from the repository root. Measured in the same run:

1. x real time of :class:`sim_backend.model.planar.PlanarRig` at its default tolerances, 20 s of
   the longitudinal run from rest (Table 3's wheel, mu = 0.31), as one ``advance`` and as 1 ms
   advances (how a 1 kHz simulated device would drive it); the goal is 50x;
2. the sweep's scaling: the same 4-case grid with 1 and with 2 worker processes.
"""

from __future__ import annotations

import time

from sim_backend.model.planar import PlanarRig
from sim_backend.model.planar_params import PlanarParams
from sim_backend.sweep import grid, run_grid

SIM_S = 20.0


def _x_real_time(chunk_s: float | None) -> float:
    rig = PlanarRig(PlanarParams(mu=0.31))
    t0 = time.perf_counter()
    if chunk_s is None:
        rig.advance(SIM_S, 1.0)
    else:
        for _ in range(round(SIM_S / chunk_s)):
            rig.advance(chunk_s, 1.0)
    return SIM_S / (time.perf_counter() - t0)


def main() -> None:
    one = _x_real_time(None)
    ms = _x_real_time(1e-3)
    print(f"planar model, {SIM_S:g} s longitudinal run: {one:.1f}x real time (one advance)")
    print(f"planar model, 1 ms advances: {ms:.1f}x real time (goal: 50x)")
    cases = grid([0.31, 0.35, 0.45, 0.52], [1.0], ["long"], revs=11.0)
    walls = {}
    for n in (1, 2):
        t0 = time.perf_counter()
        run_grid(cases, n)
        walls[n] = time.perf_counter() - t0
    print(
        f"sweep of {len(cases)} cases: 1 worker {walls[1]:.2f} s, 2 workers {walls[2]:.2f} s, "
        f"speed-up {walls[1] / walls[2]:.2f}"
    )


if __name__ == "__main__":
    main()
