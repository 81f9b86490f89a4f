"""Prescribed motion (ideal speed control) and the threshold below which the case never moves."""

from __future__ import annotations

import math

import pytest

from sim_backend.model import equations as eq
from sim_backend.model.line import Mode, TransitionKind
from sim_backend.model.params import Params
from sim_backend.model.prescribed import (
    ConstantSpeed,
    PrescribedRig,
    find_stick_threshold,
    moves_at_constant_speed,
)

P = Params()


def _closed_form_by_brute_force(p: Params) -> float:
    """The threshold from the stick condition sampled over phi (no algebra), by bisection."""

    def holds(w: float) -> bool:
        a1 = p.m1_kg * p.a_m * w * w
        return all(
            a1 * abs(math.sin(ph)) <= p.mu * ((p.m_kg + p.m1_kg) * p.g_m_s2 + a1 * math.cos(ph))
            for ph in (2 * math.pi * i / 200_000 for i in range(200_000))
        )

    lo, hi = 0.0, 100.0
    for _ in range(45):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if holds(mid) else (lo, mid)
    return lo


def test_closed_form_matches_the_stick_condition() -> None:
    w = eq.stick_threshold_rad_s(P)
    assert w == pytest.approx(_closed_form_by_brute_force(P), rel=1e-8)
    assert w * 60 / (2 * math.pi) == pytest.approx(125.0, abs=0.05)  # note in the issue


@pytest.mark.parametrize("mu", [0.3, 0.1, 0.52, 1.2])
def test_simulated_threshold_matches_closed_form(mu: float) -> None:
    p = Params(mu=mu)
    assert find_stick_threshold(p) == pytest.approx(eq.stick_threshold_rad_s(p), rel=1e-10)


def test_below_threshold_the_case_never_moves() -> None:
    w = eq.stick_threshold_rad_s(P) * (1 - 1e-6)
    rig = PrescribedRig(P, ConstantSpeed(w))
    tr = rig.run(10 * 2 * math.pi / w, rate_hz=500.0)
    assert not tr.transitions
    assert all(x == 0.0 for x in tr.x_m) and all(m is Mode.STICK for m in tr.mode)
    assert not moves_at_constant_speed(P, w)


def test_just_above_threshold_it_slides() -> None:
    w = eq.stick_threshold_rad_s(P) * (1 + 1e-6)
    assert moves_at_constant_speed(P, w)
    seen = []
    rig = PrescribedRig(P, ConstantSpeed(w), on_transition=seen.append)
    rig.advance(2 * 2 * math.pi / w)
    assert seen and seen[0].kind is TransitionKind.STICK_TO_SLIP
    # the slide starts where |sin(phi)| - mu*cos(phi) peaks: tan(phi) = -1/mu, phi in (pi/2, pi)
    phi_star = math.pi - math.atan(1 / P.mu)
    assert math.remainder(seen[0].phi_rad - phi_star, 2 * math.pi) == pytest.approx(0, abs=1e-2)


def test_prescribed_without_friction_conserves_momentum() -> None:
    # The wheel starts at full speed with the case at rest, so the centre of mass starts with
    # v0 = xi*omega (eq. 3) and keeps it: with mu = 0 nothing acts on it horizontally.
    p = Params(mu=0.0)
    w = 9.0
    xi = p.m1_kg * p.a_m / (p.m_kg + p.m1_kg)
    rig = PrescribedRig(p, ConstantSpeed(w))
    tr = rig.run(3.0, rate_hz=100.0)
    xc = [eq.centre_of_mass_x(p, x, ph) for x, ph in zip(tr.x_m, tr.phi_rad, strict=True)]
    assert max(abs(c - xc[0] - xi * w * t) for c, t in zip(xc, tr.t_s, strict=True)) < 1e-9
    assert all(m is Mode.SLIP for m in tr.mode[1:])


def test_prescribed_torque_and_forces() -> None:
    rig = PrescribedRig(P, ConstantSpeed(14.0))
    tr = rig.run(2.0, rate_hz=1000.0)
    assert tr.transitions and tr.stick_share < 1.0
    assert all(abs(f) <= P.mu * n * (1 + 1e-12) for f, n in zip(tr.F_n, tr.N_n, strict=True))
    # In stick, the ideal controller's torque only fights gravity (constant speed, case still).
    for ph, m, mode in zip(tr.phi_rad, tr.M_n_m, tr.mode, strict=True):
        if mode is Mode.STICK:
            assert m == pytest.approx(P.m1_kg * P.a_m * P.g_m_s2 * math.sin(ph), abs=1e-12)
    st = rig.state
    assert st.omega_rad_s == 14.0 and st.phi_rad == pytest.approx(28.0)
