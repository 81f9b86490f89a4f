"""Benchmark of the planar model: simulated seconds per wall second, and the sweep's scaling.

Run ``python benchmarks/bench_planar.py`` from the repository root. Measured in the same run:

1. x real time of :class:`sim_backend.model.planar.PlanarRig` at its default tolerances, 20 s
   from rest at mu = 0.31: the longitudinal run (Table 3's wheel) and the transversal run (the
   case turning, through stick, slide and pivot), as one ``advance`` and as 1 ms advances (how a
   1 kHz simulated device drives it); the goal is 50x;
2. the sweep's scaling: the paper's Fig. 3/4 grid (20 cases) with 1 and with 2 worker processes.
"""

from __future__ import annotations

import time

from eccbridge.studies.sweep import paper_grid, run_grid
from sim_backend.model.planar import PlanarRig
from sim_backend.model.planar_params import PlanarParams

SIM_S = 20.0


def _x_real_time(chunk_s: float | None, wheel: int) -> float:
    rig = PlanarRig(PlanarParams(mu=0.31))
    duties = (1.0, 0.0) if wheel == 1 else (0.0, 1.0)
    t0 = time.perf_counter()
    if chunk_s is None:
        rig.advance(SIM_S, *duties)
    else:
        for _ in range(round(SIM_S / chunk_s)):
            rig.advance(chunk_s, *duties)
    return SIM_S / (time.perf_counter() - t0)


REPEATS = 3  # a shared 2-core machine is noisy: best and median of three runs


def _best_median(chunk_s: float | None, wheel: int) -> tuple[float, float]:
    xs = sorted(_x_real_time(chunk_s, wheel) for _ in range(REPEATS))
    return xs[-1], xs[len(xs) // 2]


def main() -> None:
    print(f"planar model, {SIM_S:g} s runs from rest at mu = 0.31, best / median of {REPEATS}:")
    for wheel, name in ((1, "longitudinal"), (2, "transversal")):
        one, one_med = _best_median(None, wheel)
        ms, ms_med = _best_median(1e-3, wheel)
        print(
            f"  {name}: {one:.1f}x / {one_med:.1f}x real time (one advance), "
            f"{ms:.1f}x / {ms_med:.1f}x (1 ms advances); goal 50x"
        )
    cases = paper_grid()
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
