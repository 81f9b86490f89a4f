"""Pointwise checks of the right-hand sides: eqs. (6)-(7) against eq. (1), eq. (3)'s balances.

Three formulations must agree at arbitrary states: the paper's Delta formulas (module
``equations``), the integrator's inlined closures (``line.make_accel``) and the tests' own 3x3
Lagrange system with N as an unknown (``test_model_reference``). Then the balances of eq. (3)
must hold at every instant: ``d(T+Pi)/dt = F*v + M*omega`` and ``(m+m1)*dv0/dt = F``.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from test_model_reference import slip_solve, stick_solve

from sim_backend.model import equations as eq
from sim_backend.model.line import make_accel
from sim_backend.model.params import Params

phis = st.floats(min_value=-20.0, max_value=20.0)
omegas = st.floats(min_value=-30.0, max_value=30.0)
duties = st.floats(min_value=-1.0, max_value=1.0)
signs = st.sampled_from([-1, 1])
params = st.builds(
    Params,
    m_kg=st.floats(min_value=0.3, max_value=5.0),
    m1_kg=st.floats(min_value=0.05, max_value=1.0),
    a_m=st.floats(min_value=0.01, max_value=0.1),
    mu=st.floats(min_value=0.0, max_value=0.8),
)


@given(params, phis, omegas, duties, signs)
def test_slip_formulations_agree(p: Params, phi: float, omega: float, d: float, s: int) -> None:
    torque = d * p.M0_n_m - p.k_n_m_s * omega
    vd, pdd = eq.slip_accelerations(p, phi, omega, torque, s)
    vd2, pdd2 = make_accel(p, s, d)(phi, omega)
    vd3, pdd3, n3 = slip_solve(p, phi, omega, d, s)
    assert vd == pytest.approx(vd3, rel=1e-9, abs=1e-9)
    assert pdd == pytest.approx(pdd3, rel=1e-9, abs=1e-7)
    assert vd2 == pytest.approx(vd3, rel=1e-9, abs=1e-9)
    assert pdd2 == pytest.approx(pdd3, rel=1e-9, abs=1e-7)
    assert eq.normal_force(p, phi, omega, pdd) == pytest.approx(n3, rel=1e-9, abs=1e-9)


@given(params, phis, omegas, duties)
def test_stick_formulations_agree(p: Params, phi: float, omega: float, d: float) -> None:
    torque = d * p.M0_n_m - p.k_n_m_s * omega
    pdd = eq.stick_phiddot(p, phi, torque)
    pdd3, n3, f3 = stick_solve(p, phi, omega, d)
    assert make_accel(p, 0, d)(phi, omega) == (0.0, pytest.approx(pdd3, rel=1e-9, abs=1e-7))
    assert pdd == pytest.approx(pdd3, rel=1e-9, abs=1e-7)
    assert eq.normal_force(p, phi, omega, pdd) == pytest.approx(n3, rel=1e-9, abs=1e-9)
    assert eq.stick_friction(p, phi, omega, pdd) == pytest.approx(f3, rel=1e-9, abs=1e-9)


def _energy_rate(p: Params, v: float, phi: float, omega: float, vd: float, pdd: float) -> float:
    """d(T+Pi)/dt by the chain rule on T and Pi of eq. (1)."""
    m1, a, mt = p.m1_kg, p.a_m, p.m_kg + p.m1_kg
    cs, sn = math.cos(phi), math.sin(phi)
    dt_dv = mt * v + m1 * a * omega * cs
    dt_dw = m1 * a * a * omega + m1 * a * v * cs
    dt_dphi = -m1 * a * v * omega * sn
    dpi_dphi = m1 * a * p.g_m_s2 * sn
    return dt_dv * vd + dt_dw * pdd + (dt_dphi + dpi_dphi) * omega


@given(params, phis, omegas, duties, signs, st.floats(min_value=-1.0, max_value=1.0))
def test_power_balance_of_eq_3_in_slip(
    p: Params, phi: float, omega: float, d: float, s: int, v_abs: float
) -> None:
    v = s * abs(v_abs)
    torque = d * p.M0_n_m - p.k_n_m_s * omega
    vd, pdd = eq.slip_accelerations(p, phi, omega, torque, s)
    n = eq.normal_force(p, phi, omega, pdd)
    f = -p.mu * n * s
    lhs = _energy_rate(p, v, phi, omega, vd, pdd)
    rhs = f * v + torque * omega
    assert lhs == pytest.approx(rhs, rel=1e-8, abs=1e-8)


@given(params, phis, omegas, duties, signs)
def test_momentum_balance_of_eq_3_in_slip(
    p: Params, phi: float, omega: float, d: float, s: int
) -> None:
    torque = d * p.M0_n_m - p.k_n_m_s * omega
    vd, pdd = eq.slip_accelerations(p, phi, omega, torque, s)
    f = -p.mu * s * eq.normal_force(p, phi, omega, pdd)
    xi = p.m1_kg * p.a_m / (p.m_kg + p.m1_kg)
    # d v0/dt with v0 = v + xi*omega*cos(phi)
    dv0 = vd + xi * (pdd * math.cos(phi) - omega * omega * math.sin(phi))
    assert (p.m_kg + p.m1_kg) * dv0 == pytest.approx(f, rel=1e-8, abs=1e-8)


def test_com_velocity_is_derivative_of_com_position() -> None:
    p = Params()
    h = 1e-6
    x, v, phi, om = 0.1, 0.02, 1.2, 7.0
    num = (
        eq.centre_of_mass_x(p, x + v * h, phi + om * h)
        - eq.centre_of_mass_x(p, x - v * h, phi - om * h)
    ) / (2 * h)
    assert eq.centre_of_mass_velocity(p, v, phi, om) == pytest.approx(num, rel=1e-8)


def test_determinant_criterion() -> None:
    # Table 3 is far from the singular sliding equations ...
    assert eq.min_determinant_ratio(Params()) > 0.9
    # ... and the criterion matches a brute-force minimum of eq. (7) over phi and s.
    for p in (Params(), Params(m_kg=0.05, mu=2.0), Params(mu=1.5, m_kg=0.2)):
        brute = min(
            eq.determinant(p, 2 * math.pi * i / 20000, s) for i in range(20000) for s in (-1, 1)
        )
        ratio = brute / (p.m_kg * p.m1_kg * p.a_m**2)
        assert ratio == pytest.approx(eq.min_determinant_ratio(p), abs=1e-6)
