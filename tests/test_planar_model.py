"""The planar model: 1-D reduction, exact stick, normal-force balances, imbalance drift."""

from __future__ import annotations

import math

import numpy as np
import pytest

from eccbridge.errors import ModelError, UsageError
from sim_backend.model.line import LineRig
from sim_backend.model.params import Params
from sim_backend.model.planar import PlanarMode, PlanarRig, PlanarState
from sim_backend.model.planar_params import PlanarParams

# Stated tolerance of the 1-D reduction: |x_planar - x_line| <= 1e-7 m over 3 s at rtol 1e-10
# (measured: about 1.2e-8 m; the velocity-threshold capture of near-stops is the main source).
REDUCTION_TOL_M = 1e-7


@pytest.mark.parametrize("duty", [1.0, -1.0])
def test_reduces_to_the_paper_1d_model(duty: float) -> None:
    line = Params()
    lr = LineRig(line, rtol=1e-10, atol=1e-12)
    pr = PlanarRig(PlanarParams.from_line(line, p2x_m=0.0), rtol=1e-10, atol=1e-12)
    worst = 0.0
    for _ in range(30):
        a = lr.advance(0.1, duty)
        b = pr.advance(0.1, duty, 0.0)
        worst = max(worst, abs(a.x_m - b.x_m))
        assert b.y_m == 0.0 and b.theta_rad == 0.0
        assert abs(a.phi_rad - b.phi1_rad) < 1e-5
    assert abs(a.x_m) > 0.05  # it did move
    print("worst 1-D reduction error (m):", worst)
    assert worst <= REDUCTION_TOL_M
    assert pr.transition_count > 10


def test_sum_of_normal_forces_is_eq_2_in_stick() -> None:
    line = Params()
    pp = PlanarParams.from_line(line)
    pr = PlanarRig(pp)
    pr.advance(0.05, 1.0)
    st = pr.state
    assert st.mode is PlanarMode.STICK
    n = pr.normal_forces()
    # eq. (2) in stick: N = (m+m1) g + m1 a (phidd sin + omega^2 cos), phidd from eq. 5's third
    ph, om = st.phi1_rad, st.omega1_rad_s
    torque = line.M0_n_m - line.k_n_m_s * om
    phdd = (torque - line.m1_kg * line.g_m_s2 * line.a_m * math.sin(ph)) / (
        line.m1_kg * line.a_m**2
    )
    n_eq2 = (pp.total_mass_kg) * line.g_m_s2 + line.m1_kg * line.a_m * (
        phdd * math.sin(ph) + om * om * math.cos(ph)
    )
    assert sum(n) == pytest.approx(n_eq2, rel=1e-12)
    # the linear law: front feet share equally, rear feet share equally (no lateral load)
    assert n[0] == pytest.approx(n[1], rel=1e-12) and n[2] == pytest.approx(n[3], rel=1e-12)


def test_no_creep_in_stick() -> None:
    pr = PlanarRig(PlanarParams(mu=0.31, cy_m=0.004))
    frozen: list[tuple[float, ...]] = []
    seen_stick = 0
    last: tuple[float, ...] | None = None
    for _ in range(1500):
        st = pr.advance(0.002, 1.0)
        body = (st.x_m, st.y_m, st.theta_rad, st.vx_m_s, st.vy_m_s, st.omega_z_rad_s)
        if st.mode is PlanarMode.STICK:
            if last is not None:
                frozen.append(body)
                assert body == last, "the body moved during stick"
                seen_stick += 1
            last = body
        else:
            last = None
    assert seen_stick > 100 and frozen
    assert abs(pr.state.x_m) > 0.05


def test_stick_threshold_matches_the_1d_cone() -> None:
    # gauge of a purely longitudinal load on the symmetric rig is |Px| / (mu * sum N)
    pr = PlanarRig(PlanarParams.from_line(Params(), p2x_m=0.0))
    n = (3.0, 3.0, 2.0, 2.0)
    gam, d = pr.gauge((1.2, 0.0, 0.0), n)
    assert gam == pytest.approx(1.2 / (0.3 * 10.0), rel=1e-12)
    assert d[1] == 0.0 and d[2] == 0.0


def test_gauge_of_a_pure_moment() -> None:
    pp = PlanarParams(mu=0.5)
    pr = PlanarRig(pp)
    r = math.hypot(pp.foot_dx_m, pp.foot_dy_m) / 2.0
    gam, _d = pr.gauge((0.0, 0.0, 0.7), (2.0, 2.0, 2.0, 2.0))
    # a pure yaw about the centre: every foot at the same distance r, so max moment mu*sum(N)*r
    assert gam == pytest.approx(0.7 / (0.5 * 8.0 * r), rel=1e-9)


def test_imbalance_makes_the_straight_run_drift() -> None:
    sym = PlanarRig(PlanarParams(mu=0.31), max_steps=20000).advance(3.0, 1.0)
    assert sym.y_m == 0.0 and sym.theta_rad == 0.0
    off = PlanarRig(PlanarParams(mu=0.31, cy_m=0.01), max_steps=40000).advance(3.0, 1.0)
    assert abs(off.theta_rad) > 0.03
    assert abs(off.y_m) > 1e-3
    # and the drift changes side with the imbalance
    mirror = PlanarRig(PlanarParams(mu=0.31, cy_m=-0.01), max_steps=40000).advance(3.0, 1.0)
    assert mirror.theta_rad == pytest.approx(-off.theta_rad, rel=1e-6)


def test_frictionless_centre_of_mass_stays_put() -> None:
    pp = PlanarParams(mu=0.0, cy_m=0.003, p2x_m=0.03)
    pr = PlanarRig(pp, rtol=1e-10, atol=1e-12)
    st = pr.advance(0.5, 0.5, 0.3)

    def com(s: PlanarState) -> np.ndarray:
        c, sn = math.cos(s.theta_rad), math.sin(s.theta_rad)
        pts = (
            (pp.m_case_kg, pp.cx_m, pp.cy_m),
            (pp.m1_kg, pp.p1x_m + pp.a1_m * math.sin(s.phi1_rad), pp.p1y_m),
            (pp.m2_kg, pp.p2x_m, pp.p2y_m + pp.a2_m * math.sin(s.phi2_rad)),
        )
        acc = np.zeros(2)
        for m, bx, by in pts:
            acc += m * np.array([s.x_m + c * bx - sn * by, s.y_m + sn * bx + c * by])
        return acc / pp.total_mass_kg

    start = com(PlanarState())
    assert np.max(np.abs(com(st) - start)) < 1e-9
    assert st.mode is PlanarMode.SLIP


def test_bad_inputs() -> None:
    with pytest.raises(UsageError):
        PlanarParams(mu=-1.0)
    with pytest.raises(UsageError):
        PlanarParams(h1_m=0.01)
    with pytest.raises(UsageError):
        PlanarParams().with_overrides(["nope=1"])
    with pytest.raises(UsageError):
        PlanarRig(PlanarParams()).advance(-1.0, 1.0)


def test_lift_off_is_an_error() -> None:
    pp = PlanarParams(M0_n_m=3.0, k_n_m_s=0.02, h1_m=0.3)
    with pytest.raises(ModelError, match="lift-off"):
        PlanarRig(pp, max_steps=50000).advance(2.0, 1.0)


def test_unmodelled_pivot_is_reported_not_skipped() -> None:
    # the transversal wheel on glass drives a slide towards a pivot (not modelled): the run must
    # end with a ModelError naming the cause, never silently jump over time
    rig = PlanarRig(PlanarParams(mu=0.52), max_steps=40000)
    with pytest.raises(ModelError, match=r"Zeno|pivot"):
        rig.advance(1.0, 0.0, 1.0)
    assert rig.t_s < 1.0
