"""The planar model's C step (planar_native.c) against its Python reference, step and run."""

from __future__ import annotations

import math
import random

import pytest
from toolcheck import require_tool

from sim_backend.model import planar_native
from sim_backend.model.planar import PlanarMode, PlanarRig
from sim_backend.model.planar_params import PlanarParams


@pytest.fixture(scope="module", autouse=True)
def _native_built() -> None:
    require_tool("gcc")
    if planar_native.library() is None:
        pytest.fail("gcc is here but the planar model's native step did not build")


def _close(a: list[float], b: list[float], rel: float = 1e-12) -> bool:
    return all(abs(x - y) <= rel * max(abs(x), abs(y)) + 1e-300 for x, y in zip(a, b, strict=True))


def _random_state(rng: random.Random) -> list[float]:
    return [
        rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(-3, 3),
        rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-2, 2),
        rng.uniform(-6, 6), rng.uniform(-15, 15), rng.uniform(-6, 6), rng.uniform(-15, 15),
    ]  # fmt: skip


@pytest.mark.parametrize("mode", ["stick", "slip", "pivot"])
def test_one_step_matches_the_python_step(mode: str) -> None:
    rng = random.Random(7)
    rig = PlanarRig(PlanarParams(mu=0.37, cy_m=0.003, p2y_m=0.004))
    nat = rig._native
    assert nat is not None
    for trial in range(40):
        rig._torque1, rig._torque2 = rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)
        rig._stick = mode == "stick"
        rig._pivot = trial % 4 if mode == "pivot" else -1
        rig._pivot_sense = 1.0 if trial % 8 < 4 else -1.0
        rig._pivot_xy = (rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1))
        rig._set_dref((rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-10, 10)))
        y = _random_state(rng)
        rig._native = None
        k1 = rig._rhs(y)
        y5p, k7p, errp = rig._step(y, 1e-3, k1)
        stages_p = rig._stages
        rig._native = nat
        y5n, k7n, errn = rig._step(y, 1e-3, k1)
        assert _close(y5p, y5n) and _close(k7p, k7n) and _close(stages_p, rig._stages)
        # the error estimate is a difference of nearly equal sums: ulps of the stages show up
        # magnified, in units of the tolerance (where 1 decides acceptance)
        assert abs(errn - errp) <= 1e-7
        rhs = nat.rhs(y)
        assert rhs is not None and _close(rhs, k1)


@pytest.mark.parametrize("duties", [(1.0, 0.0), (0.0, 1.0)])
def test_whole_runs_agree(duties: tuple[float, float]) -> None:
    runs = []
    for native in (True, False):
        rig = PlanarRig(PlanarParams(mu=0.31), native=native)
        modes = []
        for _ in range(200):
            st = rig.advance(0.01, *duties)
            modes.append(st.mode)
        runs.append((rig.state, modes, rig.transition_count))
    (a, ma, na), (b, mb, nb) = runs
    assert ma == mb and na == nb
    assert PlanarMode.SLIP in ma
    for name in ("x_m", "y_m", "theta_rad", "phi1_rad", "phi2_rad"):
        assert getattr(a, name) == pytest.approx(getattr(b, name), rel=1e-9, abs=1e-12), name
    assert abs(a.x_m) + abs(a.theta_rad) > 1e-3 and math.isfinite(a.x_m)
