"""Benchmark of identification: fit time of a 10 s run as a fraction of the run's duration.

Run ``python benchmarks/bench_fit.py`` from the repository root. It records the 10 s
identification run (examples/profiles/ident-line.toml) of Table 3's rig on the simulated device
(lockstep, 1 Mbaud, the telemetry rate below, ground truth plus 0.5 mm noise as the pose), then
fits mu, M0 and k with their profile-likelihood intervals three times, and prints the best and
the median of fit time / run duration, in CPU time of this process (one core: the fit is single
threaded) and in wall time (which a loaded machine stretches). The goal is a ratio under 0.5
(a 10 s run fitted in under 5 s). ``--rate HZ`` (default 500) sets the telemetry rate; 100 is
what a real rig at 115200 baud gives.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from identify_runs import IDENT_LINE, TrueRig, record, with_pose_noise

from eccbridge.studies.identify import fit_line, load_run
from sim_backend.model.params import Params

REPEATS = 3  # a shared 2-core machine is noisy: best and median of three fits


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=int, default=500, help="telemetry rate of the run (Hz)")
    args = ap.parse_args()
    rig = TrueRig(0.3, 0.341, 0.020)
    with tempfile.TemporaryDirectory() as d:
        raw = record(rig, IDENT_LINE, Path(d) / "run.csv", rate_hz=args.rate)
        run = load_run(with_pose_noise(raw, Path(d) / "noisy.csv", 0.5e-3, 0))
    duration = run.duration_s
    cpu, wall, sims = [], [], 0
    for _ in range(REPEATS):
        c0, w0 = time.process_time(), time.perf_counter()
        res = fit_line(run, Params())
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
        sims = res.simulations
    cpu.sort()
    wall.sort()
    print(
        f"fit of a {duration:.2f} s run at {args.rate} Hz (mu, M0, k and their profile "
        f"intervals; {sims} simulations), best / median of {REPEATS}:"
    )
    print(
        f"  CPU time  {cpu[0]:.2f} / {cpu[1]:.2f} s: ratio {cpu[0] / duration:.3f} / "
        f"{cpu[1] / duration:.3f} of the run's duration (goal < 0.5)"
    )
    print(
        f"  wall time {wall[0]:.2f} / {wall[1]:.2f} s: ratio {wall[0] / duration:.3f} / "
        f"{wall[1] / duration:.3f}"
    )
    for e in res.estimates:
        print(
            f"  {e.name} = {e.value:.6g} [{e.low:.6g}, {e.high:.6g}] (true "
            f"{getattr(rig, e.name):g})"
        )


if __name__ == "__main__":
    main()
