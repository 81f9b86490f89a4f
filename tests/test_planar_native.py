"""The planar model's C engine (planar_native.c) against its Python reference (planar_contact).

The layout of the shared structs, one step in every mode, and whole runs: the same mode after
every advance, the same counters, states within tight tolerances, the same errors.
"""

from __future__ import annotations

import ctypes
import dataclasses
import math
import random

import pytest
from toolcheck import require_tool

from sim_backend.model import planar_native
from sim_backend.model.errors import ModelError
from sim_backend.model.planar import PlanarMode, PlanarRig, PlanarState
from sim_backend.model.planar_constants import PlanarConstants
from sim_backend.model.planar_contact import PlanarEngine
from sim_backend.model.planar_params import PlanarParams


@pytest.fixture(scope="module")
def lib() -> ctypes.CDLL:
    require_tool("gcc")
    built = planar_native.library()
    if built is None:
        pytest.fail("gcc is here but the planar model's native engine did not build")
    return built


def test_struct_layouts_match_the_compilers(lib: ctypes.CDLL) -> None:
    for which, struct in ((0, planar_native.ConstantsStruct), (1, planar_native.RunStruct)):
        names = [f[0] for f in struct._fields_]
        offsets = (ctypes.c_size_t * len(names))()
        size = lib.planar_layout(which, offsets)
        assert size == ctypes.sizeof(struct), struct.__name__
        assert list(offsets) == [getattr(struct, n).offset for n in names], struct.__name__
    # the constants struct is the dataclass, field for field
    assert [f.name for f in dataclasses.fields(PlanarConstants)] == [
        f[0] for f in planar_native.ConstantsStruct._fields_
    ]
    assert [lib.planar_mode_code(m.value) for m in PlanarMode] == [m.value for m in PlanarMode]


def _close(a: list[float], b: list[float], rel: float = 1e-12) -> bool:
    return all(abs(x - y) <= rel * max(abs(x), abs(y)) + 1e-300 for x, y in zip(a, b, strict=True))


def _random_state(rng: random.Random) -> list[float]:
    return [
        rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(-3, 3),
        rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-2, 2),
        rng.uniform(-6, 6), rng.uniform(-15, 15), rng.uniform(-6, 6), rng.uniform(-15, 15),
    ]  # fmt: skip


@pytest.mark.parametrize("mode", list(PlanarMode))
def test_one_step_matches_the_python_step(lib: ctypes.CDLL, mode: PlanarMode) -> None:
    rng = random.Random(7)
    c = PlanarRig(PlanarParams(mu=0.37, cy_m=0.003, p2y_m=0.004), native=False).constants
    for trial in range(40):
        y = _random_state(rng)
        py = PlanarEngine(c, 0.0, y.copy())
        nat = planar_native.NativeEngine(lib, c, 0.0, y.copy())
        py.torque1, py.torque2 = rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)
        py.mode = mode
        py.pivot = trial % 4 if mode is PlanarMode.PIVOT else -1
        py.pivot_sense = 1.0 if trial % 8 < 4 else -1.0
        py.pivot_x, py.pivot_y = rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1)
        py.set_dref((rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-10, 10)))
        run = nat.run
        run.torque1, run.torque2, run.mode = py.torque1, py.torque2, int(mode)
        run.pivot, run.pivot_sense = py.pivot, py.pivot_sense
        run.pivot_x, run.pivot_y = py.pivot_x, py.pivot_y
        for j, (ox, oy) in enumerate(py.offsets):
            run.offsets[j][0], run.offsets[j][1] = ox, oy
        py.k1 = py.deriv(0.0, py.y)
        dy = (ctypes.c_double * 10)()
        assert lib.planar_deriv(nat.addr, (ctypes.c_double * 10)(*y), dy) == 0
        assert _close(dy[:], py.k1)
        st = py.trial(1e-3)
        y5, stages, err = (ctypes.c_double * 10)(), (ctypes.c_double * 60)(), ctypes.c_double()
        assert lib.planar_trial(nat.addr, 1e-3, y5, stages, ctypes.byref(err)) == 0
        assert _close(y5[:], st.y)
        assert _close(stages[:], [v for k in (st.k1, st.k3, st.k4, st.k5, st.k6, st.k7) for v in k])
        # the error estimate is a difference of nearly equal sums: ulps of the stages show up
        # magnified, in units of the tolerance (where 1 decides acceptance)
        assert abs(err.value - st.err) <= 1e-7


def _run_both(
    params: PlanarParams,
    duties: list[tuple[float, float]],
    dt_s: float,
    **kw: float,
) -> list[tuple[PlanarRig, list[PlanarMode], str]]:
    out = []
    for native in (True, False):
        rig = PlanarRig(params, native=native, **kw)  # type: ignore[arg-type]
        modes: list[PlanarMode] = []
        error = ""
        try:
            for d1, d2 in duties:
                modes.append(rig.advance(dt_s, d1, d2).mode)
        except ModelError as exc:
            error = str(exc)
        out.append((rig, modes, error))
    return out


COUNTERS = ("steps", "rejected", "transition_count", "pivots", "grazes", "captures")


@pytest.mark.parametrize(
    ("name", "params", "duties", "dt_s"),
    [
        ("longitudinal", PlanarParams(mu=0.31), [(1.0, 0.0)] * 1500, 1e-3),
        ("transversal", PlanarParams(mu=0.31), [(0.0, 1.0)] * 1500, 1e-3),
        ("pivots on glass", PlanarParams(mu=0.52, cx_m=0.0, h2_m=0.065), [(0.0, -1.0)] * 800, 2e-3),
        (
            "duty schedule",
            PlanarParams(mu=0.35, cy_m=0.004),
            [(1.0 if i % 300 < 200 else -0.6, 0.8 if i % 500 < 250 else 0.0) for i in range(1500)],
            1e-3,
        ),
        ("both wheels to lift-off", PlanarParams(mu=0.31), [(1.0, 1.0)] * 300, 1e-2),
        ("grazes on glass", PlanarParams(mu=0.52), [(0.0, 1.0)] * 2900, 1e-3),
    ],
)
def test_whole_runs_agree(
    lib: ctypes.CDLL,
    name: str,
    params: PlanarParams,
    duties: list[tuple[float, float]],
    dt_s: float,
) -> None:
    (nat, mn, en), (ref, mp, ep) = _run_both(params, duties, dt_s)
    assert isinstance(nat.engine, planar_native.NativeEngine)
    assert isinstance(ref.engine, PlanarEngine)
    assert mn == mp and en == ep, name
    assert {getattr(nat, k) for k in COUNTERS} and all(
        getattr(nat, k) == getattr(ref, k) for k in COUNTERS
    ), [(k, getattr(nat, k), getattr(ref, k)) for k in COUNTERS]
    a, b = nat.state, ref.state
    # the body to 1e-9 (relative) or 1e-12 m; the wheels below one step's tolerance, rtol*(|w|+1)
    for field, floor in (
        ("x_m", 1e-12), ("y_m", 1e-12), ("theta_rad", 1e-12), ("vx_m_s", 1e-12),
        ("vy_m_s", 1e-12), ("omega_z_rad_s", 1e-12), ("phi1_rad", 1e-9), ("phi2_rad", 1e-9),
        ("omega1_rad_s", 1e-8), ("omega2_rad_s", 1e-8),
    ):  # fmt: skip
        assert getattr(a, field) == pytest.approx(getattr(b, field), rel=1e-9, abs=floor), field
    # event times: located to a few ulps of the switching function, whose last digits differ
    assert nat.stick_time_s == pytest.approx(ref.stick_time_s, rel=1e-7, abs=1e-12)
    assert nat.pivot_time_s == pytest.approx(ref.pivot_time_s, rel=1e-7, abs=1e-12)
    assert nat.max_capture_m_s == pytest.approx(ref.max_capture_m_s, rel=1e-6, abs=1e-8)  # m/s
    assert nat.contact_forces() == pytest.approx(ref.contact_forces(), rel=1e-9, abs=1e-9)
    assert math.isfinite(a.x_m) and abs(a.x_m) + abs(a.theta_rad) > 1e-3  # it moved
    assert len(set(mn)) >= 2  # through more than one mode
    if name == "both wheels to lift-off":
        assert "lift-off" in en
    if name == "pivots on glass":
        assert nat.pivots > 3
    if name == "grazes on glass":
        assert nat.grazes > 0


def test_a_moving_start_agrees(lib: ctypes.CDLL) -> None:
    start = PlanarState(vx_m_s=0.05, vy_m_s=-0.02, omega_z_rad_s=0.3, omega1_rad_s=12.0)
    rigs = [PlanarRig(PlanarParams(mu=0.31), start, native=native) for native in (True, False)]
    modes = [[rig.advance(1e-3, 0.5, 0.2).mode for _ in range(300)] for rig in rigs]
    assert modes[0] == modes[1] and modes[0][0] is PlanarMode.SLIP
    assert PlanarMode.STICK in modes[0]  # the slide stopped
    a, b = (rig.state for rig in rigs)
    assert a.x_m == pytest.approx(b.x_m, rel=1e-9) and a.theta_rad == pytest.approx(b.theta_rad)


def test_the_step_budget_is_the_same(lib: ctypes.CDLL) -> None:
    errors = []
    for native in (True, False):
        rig = PlanarRig(PlanarParams(mu=0.31), native=native)
        rig.advance(0.5, 1.0, max_steps=10_000)
        with pytest.raises(ModelError, match="step limit") as info:
            rig.advance(1.0, 1.0, max_steps=3)
        errors.append((str(info.value), rig.steps))
    assert errors[0] == errors[1]
