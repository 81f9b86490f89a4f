"""Benchmark of the study executors: a 200-run sweep on local processes and on Dask.

Run ``python benchmarks/bench_studies.py [--revs N]`` from the repository root. Measured in the
same run, best and median of three (the machine is shared and noisy):

* the wall time of one 200-run grid (planar model, longitudinal wheel, ``--revs`` revolutions
  from rest, 11 by default as ``eccbridge sweep`` runs them; mu 0.30..0.52 and both senses) on 1
  and on 2 workers, local processes
  (:class:`~eccbridge.studies.executors.LocalExecutor`, pool start included) and a Dask local
  cluster of as many worker processes on 127.0.0.1 (:class:`DaskExecutor`, the cluster started
  beforehand: a Dask cluster is long-lived; its start-up is reported on its own);
* Dask's overhead: its wall time over the local processes' at the same number of workers (goal:
  within 1.2x); the speed-up from 1 to 2 workers for both.
"""

from __future__ import annotations

import argparse
import statistics
import time

from eccbridge.studies.executors import DaskExecutor, Executor, LocalExecutor
from eccbridge.studies.sweep import SweepCase, grid, run_sweep

RUNS = 200
REPEATS = 3
GOAL = 1.2


def cases(revs: float) -> list[SweepCase]:
    """The grid: 100 friction coefficients, both senses."""
    mus = [0.30 + 0.22 * k / (RUNS // 2 - 1) for k in range(RUNS // 2)]
    return grid(mus, [1.0, -1.0], ["long"], revs=revs)


def timed(revs: float, workers: int, ex: Executor | None = None) -> float:
    """Wall time of the grid on ``ex``, or on a fresh local pool of ``workers``."""
    work = cases(revs)
    t0 = time.perf_counter()
    if ex is None:
        with LocalExecutor(workers) as local:
            results = run_sweep(work, local)
    else:
        results = run_sweep(work, ex)
    wall = time.perf_counter() - t0
    assert len(results) == RUNS and all(r.status == "ok" for r in results)
    return wall


def best_median(walls: list[float]) -> tuple[float, float]:
    return min(walls), statistics.median(walls)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--revs", type=float, default=11.0, help="revolutions per run (11)")
    revs = parser.parse_args().revs
    print(f"{RUNS}-run sweep (planar model, {revs:g} revolutions each), best / median of "
          f"{REPEATS}:")  # fmt: skip
    walls: dict[tuple[str, int], tuple[float, float]] = {}
    for n in (1, 2):
        walls[("local", n)] = best_median([timed(revs, n) for _ in range(REPEATS)])
        t0 = time.perf_counter()
        with DaskExecutor(f"local:{n}") as ex:
            start = time.perf_counter() - t0
            walls[("dask", n)] = best_median([timed(revs, n, ex) for _ in range(REPEATS)])
        print(f"  Dask local cluster of {n} worker(s) started in {start:.1f} s (not timed below)")
    for (kind, n), (best, med) in walls.items():
        print(f"  {kind:5} {n} worker(s): {best:6.2f} s best, {med:6.2f} s median, "
              f"{best / RUNS * 1e3:.1f} ms per run")  # fmt: skip
    for n in (1, 2):
        ratio = walls[("dask", n)][0] / walls[("local", n)][0]
        ratio_med = walls[("dask", n)][1] / walls[("local", n)][1]
        verdict = "within" if ratio <= GOAL else "over"
        print(f"  Dask / local processes, {n} worker(s): {ratio:.2f}x best, {ratio_med:.2f}x "
              f"median ({verdict} the {GOAL}x goal)")  # fmt: skip
    for kind in ("local", "dask"):
        sp = walls[(kind, 1)][0] / walls[(kind, 2)][0]
        sp_med = walls[(kind, 1)][1] / walls[(kind, 2)][1]
        print(f"  speed-up 1 -> 2 workers, {kind}: {sp:.2f}x best, {sp_med:.2f}x median")


if __name__ == "__main__":
    main()
