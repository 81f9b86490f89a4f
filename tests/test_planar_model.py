"""The planar model: 1-D reduction, exact stick, normal-force balances, imbalance drift."""

from __future__ import annotations

import math

import numpy as np
import pytest

from eccbridge.errors import UsageError
from sim_backend.model import planar_equations as eqs
from sim_backend.model.errors import ModelError
from sim_backend.model.line import LineRig
from sim_backend.model.params import Params
from sim_backend.model.planar import PlanarMode, PlanarRig, PlanarState
from sim_backend.model.planar_params import PlanarParams

# Stated tolerance of the 1-D reduction: |x_planar - x_line| <= 1e-10 m over 3 s at rtol 1e-10
# (measured: 3.7e-13 m; in 1-D the regularisation band and the captures never act).
REDUCTION_TOL_M = 1e-10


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
    with pytest.raises(UsageError, match="max_steps"):
        PlanarRig(PlanarParams()).advance(0.1, 1.0, max_steps=0)


def test_per_advance_step_limit_stops_the_model() -> None:
    rig = PlanarRig(PlanarParams(mu=0.31))
    rig.advance(0.5, 1.0, max_steps=10_000)  # enough
    with pytest.raises(ModelError, match="step limit"):
        rig.advance(1.0, 1.0, max_steps=3)


def test_lift_off_is_an_error() -> None:
    pp = PlanarParams(M0_n_m=3.0, k_n_m_s=0.02, h1_m=0.3)
    with pytest.raises(ModelError, match="lift-off"):
        PlanarRig(pp, max_steps=50000).advance(2.0, 1.0)


# Measured error of the regularisation (docs/planar-model.md): the default v_reg = 1e-4 m/s
# against 1e-6 m/s, transversal wheel at duty 1 for 2 s: about 1e-6 m and 2e-3 degrees.
REG_TOL_M = 5e-6
REG_TOL_DEG = 0.01


def _transversal(mu: float, duration_s: float, **kw: float) -> PlanarRig:
    rig = PlanarRig(PlanarParams(mu=mu), **kw)  # type: ignore[arg-type]
    rig.advance(duration_s, 0.0, 1.0)
    return rig


@pytest.mark.parametrize("mu", [0.31, 0.52])
def test_regularisation_error_is_small(mu: float) -> None:
    coarse = _transversal(mu, 2.0).state
    fine = _transversal(mu, 2.0, v_reg_m_s=1e-6).state
    assert abs(fine.theta_rad) > math.radians(5.0)  # it turned
    assert abs(coarse.x_m - fine.x_m) < REG_TOL_M
    assert abs(coarse.y_m - fine.y_m) < REG_TOL_M
    assert abs(math.degrees(coarse.theta_rad - fine.theta_rad)) < REG_TOL_DEG


def test_rotation_falls_as_friction_rises() -> None:
    # the paper's Fig. 4: the transversal wheel turns the case less on rougher surfaces
    turned = [abs(_transversal(mu, 2.0).state.theta_rad) for mu in (0.31, 0.52)]
    assert turned[0] > 1.5 * turned[1] > 0.0


def test_pivot_foot_does_not_move_and_its_friction_stays_in_the_cone() -> None:
    # a front-heavy case on glass turns about one foot often (the balanced default rarely)
    rig = PlanarRig(PlanarParams(mu=0.52, cx_m=0.0, h2_m=0.065))
    seen = 0
    foot_at: tuple[float, float] | None = None
    while rig.t_s < 2.0:
        st = rig.advance(0.001, 0.0, 1.0)
        if st.mode is not PlanarMode.PIVOT:
            foot_at = None
            continue
        seen += 1
        e = rig.engine
        j = e.pivot
        fx, fy = rig.constants.feet[j]
        c, s = math.cos(st.theta_rad), math.sin(st.theta_rad)
        here = (st.x_m + c * fx - s * fy, st.y_m + s * fx + c * fy)
        if foot_at is None:
            foot_at = here
        assert math.dist(here, foot_at) < 1e-15
        vx, vy = eqs.foot_world_velocity(e.y, fx, fy)
        assert math.hypot(vx, vy) < 1e-15
        _dy, f_x, f_y, ct = eqs.pivot_solve(
            rig.constants, e.torque1, e.torque2, e.y, j, e.pivot_sense
        )
        n = ct.normals(rig.constants)
        assert math.hypot(f_x, f_y) <= rig.params.mu * n[j] * (1.0 + 1e-9)
    assert seen > 50  # it turned about one foot for a good part of the run
    assert rig.pivots > 3 and rig.pivot_time_s > 0.05


def test_pivot_equations_against_a_full_linear_solve() -> None:
    # the pivot's elimination (yaw about foot j, then the momentum rows for its friction)
    # against numpy solving all seven unknowns (ax, ay, eps, phi1'', phi2'', f_jx, f_jy) at once
    pp = PlanarParams(mu=0.4, p2y_m=0.01, cy_m=0.004)
    c = PlanarRig(pp).constants
    t1, t2 = 0.2, -0.1  # the motors' d*M0
    y = [0.0, 0.0, 0.3, 0.0, 0.0, -0.7, 1.1, 9.0, -2.0, 12.0]
    mu = pp.mu
    for j in range(4):
        for sense in (1.0, -1.0):
            dy, f_x, f_y, ct = eqs.pivot_solve(c, t1, t2, y, j, sense)
            n = ct.normals(c)
            px, py, lz, fz, mx, my, e1, e2 = eqs.affine_rows(c, t1, t2, y, y[5])
            jx, jy = c.feet[j]
            # friction of the other feet: -mu*N_i*s_i, N_i linear in q (the linear law)
            lx2, ly2 = pp.foot_dx_m**2, pp.foot_dy_m**2
            fr = np.zeros((3, 6))
            for fx, fy in c.feet:
                if (fx, fy) == (jx, jy):
                    continue
                dxy = np.array([fx - jx, fy - jy])
                sdir = sense * np.array([-dxy[1], dxy[0]]) / np.linalg.norm(dxy)
                n_row = np.array(fz) / 4 + fx * np.array(my) / lx2 + fy * np.array(mx) / ly2
                fr[0] -= mu * sdir[0] * n_row
                fr[1] -= mu * sdir[1] * n_row
                fr[2] -= mu * (fx * sdir[1] - fy * sdir[0]) * n_row
            lhs = [np.array(px) - fr[0], np.array(py) - fr[1], np.array(lz) - fr[2]]
            a = np.zeros((7, 7))
            b = np.zeros(7)
            for k, row in enumerate(lhs):  # row . q + const - (foot j's friction terms) = 0
                a[k, :5], b[k] = row[:5], -row[5]
            a[0, 5] = -1.0
            a[1, 6] = -1.0
            a[2, 5], a[2, 6] = jy, -jx
            for k, row in enumerate((e1, e2), start=3):
                a[k, :5], b[k] = row[:5], -row[5]
            w2 = y[5] ** 2  # kinematics: O turns about foot j
            a[5, 0], a[5, 2], b[5] = 1.0, -jy, w2 * jx
            a[6, 1], a[6, 2], b[6] = 1.0, jx, w2 * jy
            sol = np.linalg.solve(a, b)
            assert dy[5] == pytest.approx(sol[2], rel=1e-9, abs=1e-9)
            assert dy[7] == pytest.approx(sol[3], rel=1e-9, abs=1e-9)
            assert dy[9] == pytest.approx(sol[4], rel=1e-9, abs=1e-9)
            assert (f_x, f_y) == pytest.approx((sol[5], sol[6]), rel=1e-9, abs=1e-9)
            assert sum(n) > 0.0


@pytest.mark.parametrize("native", [True, False])
def test_a_denormal_duty_is_a_load_like_any_other(native: bool) -> None:
    # the gauge works on the wrench scaled to order 1 (found by the hostile-input test: a
    # duty of 1e-300 divided by zero in Weiszfeld's iteration)
    rig = PlanarRig(PlanarParams(mu=0.3), native=native)
    st = rig.advance(0.5, 1e-300, -1e-310)
    assert st.mode is PlanarMode.STICK and st.x_m == 0.0
    assert 0.0 < abs(st.phi1_rad) < 1e-290
    # and the same gauge scaled: homogeneous of degree one
    n = (3.0, 3.0, 2.0, 2.0)
    for scale in (1e-300, 1.0, 1e300):
        gam, d = rig.gauge((0.4 * scale, 0.1 * scale, 0.02 * scale), n)
        ref, d_ref = rig.gauge((0.4, 0.1, 0.02), n)
        assert gam == pytest.approx(ref * scale, rel=1e-15)
        assert d == pytest.approx(tuple(v / scale for v in d_ref), rel=1e-15)
