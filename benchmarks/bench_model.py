"""Benchmark of the line model's integrator: speed, accuracy, and speed against scipy.

Run ``python benchmarks/bench_model.py`` from the repository root. Everything is measured in
the same run on the same machine:

1. a tight reference: scipy's DOP853 at rtol 1e-12 with terminal events (the independent
   implementation in ``tests/test_model_reference.py``), Table 3, 10 s from rest;
2. for the production integrator and for ``solve_ivp`` (RK45 and DOP853, same event logic) a
   ladder of tolerances, each scored by ``|x(10 s) - x_ref(10 s)|``;
3. for each, the loosest tolerance meeting the accuracy goal (0.01 mm after 10 s), timed on a
   100 s run (best of several), giving simulated seconds per wall second and the ratio;
4. the cost of a 1 ms ``advance``, as the 1 kHz simulated device uses it.
"""

from __future__ import annotations

import importlib.util
import sys
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

from sim_backend.model.line import LineRig
from sim_backend.model.params import Params

ROOT = Path(__file__).resolve().parent.parent
GOAL_DX_M = 1e-5
ACCURACY_T_S = 10.0
SPEED_T_S = 100.0
LADDER = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8)


def _load_reference() -> ModuleType:
    path = ROOT / "tests" / "test_model_reference.py"
    spec = importlib.util.spec_from_file_location("model_reference", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while it loads
    spec.loader.exec_module(module)
    return module


def _best_time(fn: Callable[[], object], repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ref_mod = _load_reference()
    p = Params()
    print("eccbridge line model benchmark (Table 3, duty 1, from rest)")
    print(f"python {sys.version.split()[0]}")
    t0 = time.perf_counter()
    ref = ref_mod.reference_run(p, ACCURACY_T_S)
    print(
        f"tight reference: DOP853 rtol 1e-12, x(10 s) = {ref.x:.12f} m "
        f"({time.perf_counter() - t0:.2f} s)"
    )

    def prod_x(rtol: float, duration: float) -> float:
        return LineRig(p, rtol=rtol, atol=rtol * 1e-2).advance(duration, 1.0).x_m

    def scipy_x(method: str, rtol: float, duration: float) -> float:
        run = ref_mod.reference_run(p, duration, method=method, rtol=rtol, atol=rtol * 1e-2)
        return float(run.x)

    contenders: dict[str, Callable[[float, float], float]] = {
        "production": prod_x,
        "solve_ivp RK45": lambda r, d: scipy_x("RK45", r, d),
        "solve_ivp DOP853": lambda r, d: scipy_x("DOP853", r, d),
    }
    print()
    print(f"accuracy ladder: |dx| after {ACCURACY_T_S:g} s against the reference")
    print(f"{'integrator':<18}" + "".join(f"{'rtol ' + format(r, '.0e'):>14}" for r in LADDER))
    chosen: dict[str, tuple[float, float]] = {}
    ladder_errs: dict[str, list[float]] = {}
    for name, fn in contenders.items():
        errs = [abs(fn(r, ACCURACY_T_S) - ref.x) for r in LADDER]
        ladder_errs[name] = errs
        print(f"{name:<18}" + "".join(f"{e:14.2e}" for e in errs))
        ok = [(r, e) for r, e in zip(LADDER, errs, strict=True) if e <= GOAL_DX_M]
        if ok:
            chosen[name] = ok[0]

    print()
    print(
        f"speed on a {SPEED_T_S:g} s run, each at its loosest tolerance with "
        f"|dx| <= {GOAL_DX_M * 1e3:g} mm after {ACCURACY_T_S:g} s"
    )
    print(f"{'integrator':<18}{'rtol':>8}{'|dx| (m)':>12}{'wall (s)':>10}{'x real time':>13}")
    walls: dict[str, float] = {}
    for name, (rtol, err) in chosen.items():
        fn = contenders[name]
        repeat = 5 if name == "production" else 2
        wall = _best_time(lambda fn=fn, rtol=rtol: fn(rtol, SPEED_T_S), repeat)
        walls[name] = wall
        print(f"{name:<18}{rtol:>8.0e}{err:>12.2e}{wall:>10.3f}{SPEED_T_S / wall:>13.0f}")
    default_wall = _best_time(lambda: prod_x(1e-8, SPEED_T_S), 5)
    default_err = abs(prod_x(1e-8, ACCURACY_T_S) - ref.x)
    print(
        f"{'production (def.)':<18}{1e-8:>8.0e}{default_err:>12.2e}{default_wall:>10.3f}"
        f"{SPEED_T_S / default_wall:>13.0f}"
    )

    print()
    if "production" in walls:
        scipy_walls = {k: v for k, v in walls.items() if k != "production"}
        if scipy_walls:
            fastest = min(scipy_walls, key=lambda k: scipy_walls[k])
            ratio = scipy_walls[fastest] / walls["production"]
            print(
                f"ratio against the fastest solve_ivp, both meeting the accuracy goal ({fastest}): "
                f"{ratio:.1f}x faster (goal >= 10x)"
            )
            # Stricter: production at its loosest tolerance that is at least as accurate as
            # that solve_ivp run.
            target = chosen[fastest][1]
            strict = [
                (r, e)
                for r, e in zip(LADDER, ladder_errs["production"], strict=True)
                if e <= target
            ]
            if strict:
                r_s, e_s = strict[0]
                wall_s = _best_time(lambda: prod_x(r_s, SPEED_T_S), 5)
                print(
                    f"ratio with production at least as accurate (rtol {r_s:.0e}, |dx| "
                    f"{e_s:.2e} <= {target:.2e}): {scipy_walls[fastest] / wall_s:.1f}x faster"
                )
        print(
            f"production speed: {SPEED_T_S / walls['production']:.0f}x real time at the "
            f"accuracy goal, {SPEED_T_S / default_wall:.0f}x at the default tolerance "
            "(goal >= 200x)"
        )

    rig = LineRig(p)
    rig.advance(5.0, 1.0)
    n = 20_000
    t0 = time.perf_counter()
    for _ in range(n):
        rig.advance(1e-3, 1.0)
    steady = (time.perf_counter() - t0) / n
    t0 = time.perf_counter()
    for i in range(n):
        rig.advance(1e-3, 1.0 if i % 2 else 0.95)
    toggling = (time.perf_counter() - t0) / n
    print(
        f"1 ms advance (default tolerance, events included): {steady * 1e6:.1f} us at constant "
        f"duty, {toggling * 1e6:.1f} us with the duty changing every call"
    )


if __name__ == "__main__":
    main()
