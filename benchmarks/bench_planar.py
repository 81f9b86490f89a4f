"""Benchmark of the planar model: simulated seconds per second, and the sweep's scaling.

Run ``python benchmarks/bench_planar.py`` from the repository root. Measured in the same run,
each the best and the median of three (the machine is shared and noisy):

1. x real time of :class:`sim_backend.model.planar.PlanarRig` at its default tolerances from
   rest at mu = 0.31: the longitudinal run (Table 3's wheel) and the transversal run (the case
   turning, through stick, slide and pivot), as one long ``advance`` and as 1 ms advances (how a
   1 kHz simulated device drives it; goal >= 100x real time). Both as simulated seconds per
   wall second and per CPU second of this process: on a shared machine the wall clock also
   counts the time other processes had the core, the CPU time is what the model costs;
2. the baseline, measured the same way on a shorter run: the Python engine (the C engine's
   reference), and the ratio of the two;
3. the sweep's scaling: the paper's Fig. 3/4 grid (20 cases) with 1 and with 2 worker processes.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable

from eccbridge.studies.sweep import paper_grid, run_grid
from sim_backend.model.planar import PlanarRig
from sim_backend.model.planar_params import PlanarParams

SIM_S = 20.0
PYTHON_SIM_S = 2.0
REPEATS = 3  # a shared 2-core machine is noisy: best and median of three runs
GOAL_1MS = 100.0


def _x_real_time(
    sim_s: float, chunk_s: float | None, wheel: int, native: bool
) -> tuple[float, float]:
    """(simulated s per wall s, per CPU s) of one run from rest."""
    rig = PlanarRig(PlanarParams(mu=0.31), native=native)
    duties = (1.0, 0.0) if wheel == 1 else (0.0, 1.0)
    w0, c0 = time.perf_counter(), time.process_time()
    if chunk_s is None:
        rig.advance(sim_s, *duties)
    else:
        for _ in range(round(sim_s / chunk_s)):
            rig.advance(chunk_s, *duties)
    return sim_s / (time.perf_counter() - w0), sim_s / (time.process_time() - c0)


def _best_median(run: Callable[[], tuple[float, float]]) -> tuple[float, float, float, float]:
    """Best and median of the wall ratio, then of the CPU ratio."""
    runs = [run() for _ in range(REPEATS)]
    wall = sorted(r[0] for r in runs)
    cpu = sorted(r[1] for r in runs)
    mid = REPEATS // 2
    return wall[-1], wall[mid], cpu[-1], cpu[mid]


def _fmt(r: tuple[float, float, float, float]) -> str:
    return f"{r[0]:7.0f}x / {r[1]:7.0f}x wall, {r[2]:7.0f}x / {r[3]:7.0f}x CPU"


def main() -> None:
    probe = PlanarRig(PlanarParams())
    engine = type(probe.engine).__name__
    print(f"planar model ({engine}), from rest at mu = 0.31, x real time, best / median of 3")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    met = True
    for wheel, name in ((1, "longitudinal"), (2, "transversal")):
        one = _best_median(lambda wheel=wheel: _x_real_time(SIM_S, None, wheel, True))
        ms = _best_median(lambda wheel=wheel: _x_real_time(SIM_S, 1e-3, wheel, True))
        py = _best_median(lambda wheel=wheel: _x_real_time(PYTHON_SIM_S, 1e-3, wheel, False))
        print(f"  {name}, {SIM_S:g} s in one advance: {_fmt(one)}")
        print(f"  {name}, {SIM_S:g} s in 1 ms advances: {_fmt(ms)} (goal >= {GOAL_1MS:g}x)")
        print(
            f"  {name}, Python engine, {PYTHON_SIM_S:g} s in 1 ms advances: {_fmt(py)}; "
            f"C/Python {ms[2] / py[2]:.0f}x (CPU, best)"
        )
        met = met and ms[2] >= GOAL_1MS
    print(f"1 ms advances >= {GOAL_1MS:g}x real time (CPU, best): {'met' if met else 'NOT met'}")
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
