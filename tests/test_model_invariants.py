"""Invariants of whole runs of the exact stick/slip integrator (Table 3 unless stated).

Energy (eq. 3): ``T + Pi`` changes by the work of friction and motor; momentum (eq. 3): the total
momentum changes by the impulse of friction; without friction the centre of mass stays put;
a reversed motor mirrors the motion; results converge as the tolerance is tightened; stick is
exact (no creep) and there is no chattering at v = 0.
"""

from __future__ import annotations

import math
from itertools import pairwise

import pytest

from sim_backend.model import equations as eq
from sim_backend.model.line import LineRig, Mode, Trajectory, TransitionKind, simulate
from sim_backend.model.params import Params

P = Params()


@pytest.fixture(scope="module")
def fine_run() -> Trajectory:
    return simulate(P, 3.0, rate_hz=20_000.0, rtol=1e-11, atol=1e-13, include_transitions=True)


def _trapezoid(t: list[float], f: list[float]) -> float:
    return sum(
        0.5 * (f0 + f1) * (t1 - t0)
        for (t0, t1), (f0, f1) in zip(pairwise(t), pairwise(f), strict=True)
    )


def test_energy_balance_over_a_run(fine_run: Trajectory) -> None:
    tr = fine_run
    energy = [
        eq.kinetic_energy(P, v, ph, om) + eq.potential_energy(P, ph)
        for v, ph, om in zip(tr.v_m_s, tr.phi_rad, tr.omega_rad_s, strict=True)
    ]
    power = [
        f * v + m * om
        for f, v, m, om in zip(tr.F_n, tr.v_m_s, tr.M_n_m, tr.omega_rad_s, strict=True)
    ]
    friction_work = _trapezoid(tr.t_s, [f * v for f, v in zip(tr.F_n, tr.v_m_s, strict=True)])
    work = _trapezoid(tr.t_s, power)
    assert friction_work < -0.5  # the run dissipates a lot, so the balance is not trivial
    assert energy[-1] - energy[0] == pytest.approx(work, abs=1e-6 * abs(friction_work))


def test_friction_opposes_sliding(fine_run: Trajectory) -> None:
    tr = fine_run
    assert all(f * v <= 0.0 for f, v in zip(tr.F_n, tr.v_m_s, strict=True))
    assert all(abs(f) <= P.mu * n * (1 + 1e-12) for f, n in zip(tr.F_n, tr.N_n, strict=True))


def test_momentum_balance_over_a_run(fine_run: Trajectory) -> None:
    tr = fine_run
    mt = P.m_kg + P.m1_kg
    v0 = [
        eq.centre_of_mass_velocity(P, v, ph, om)
        for v, ph, om in zip(tr.v_m_s, tr.phi_rad, tr.omega_rad_s, strict=True)
    ]
    impulse = _trapezoid(tr.t_s, tr.F_n)
    magnitude = _trapezoid(tr.t_s, [abs(f) for f in tr.F_n])
    assert magnitude > 5.0
    assert mt * (v0[-1] - v0[0]) == pytest.approx(impulse, abs=1e-7 * magnitude)


def test_centre_of_mass_still_without_friction() -> None:
    p = Params(mu=0.0)
    tr = simulate(p, 5.0, rate_hz=200.0, rtol=1e-10, atol=1e-12)
    xc = [eq.centre_of_mass_x(p, x, ph) for x, ph in zip(tr.x_m, tr.phi_rad, strict=True)]
    assert max(abs(c - xc[0]) for c in xc) < 1e-9
    # ... while the case itself oscillates with the amplitude m1*a/(m+m1)
    xi = p.m1_kg * p.a_m / (p.m_kg + p.m1_kg)
    assert max(abs(x) for x in tr.x_m) == pytest.approx(xi, rel=1e-3)
    assert tr.stick_time_s == 0.0


def test_reversed_motor_mirrors_the_motion() -> None:
    fwd = simulate(P, 4.0, duty=1.0, rate_hz=50.0)
    back = simulate(P, 4.0, duty=-1.0, rate_hz=50.0)
    assert abs(fwd.final.x_m) > 0.05
    for a, b in ((fwd.x_m, back.x_m), (fwd.phi_rad, back.phi_rad), (fwd.v_m_s, back.v_m_s)):
        assert max(abs(u + w) for u, w in zip(a, b, strict=True)) < 1e-12
    assert fwd.mode == back.mode
    assert [t.slip_dir for t in fwd.transitions] == [-t.slip_dir for t in back.transitions]


def test_converges_as_tolerance_tightens() -> None:
    def final_x(rtol: float) -> float:
        return LineRig(P, rtol=rtol, atol=rtol * 1e-2).advance(5.0, 1.0).x_m

    best = final_x(1e-12)
    errors = [abs(final_x(r) - best) for r in (1e-4, 1e-6, 1e-8, 1e-10)]
    assert errors[0] > 1e-7
    assert all(b < a for a, b in pairwise(errors))
    assert errors[-1] < 1e-10


def test_stick_is_exact(fine_run: Trajectory) -> None:
    tr = fine_run
    stuck = [(t, x, v) for t, x, v, m in zip(tr.t_s, tr.x_m, tr.v_m_s, tr.mode, strict=True)
             if m is Mode.STICK]  # fmt: skip
    assert len(stuck) > 1000
    assert all(v == 0.0 for _t, _x, v in stuck)
    # within each stick phase x does not change by a single bit
    for (_t0, x0, _v0), (_t1, x1, _v1) in pairwise(stuck):
        if _t1 - _t0 < 1.5 / 20_000.0:
            assert x1 == x0


def test_transitions_sit_on_the_switching_surface(fine_run: Trajectory) -> None:
    checked = 0
    for tr in fine_run.transitions:
        if tr.kind is not TransitionKind.STICK_TO_SLIP or tr.t_s == 0.0:
            continue
        torque = P.M0_n_m - P.k_n_m_s * tr.omega_rad_s
        pdd = eq.stick_phiddot(P, tr.phi_rad, torque)
        n = eq.normal_force(P, tr.phi_rad, tr.omega_rad_s, pdd)
        f = eq.stick_friction(P, tr.phi_rad, tr.omega_rad_s, pdd)
        assert abs(abs(f) - P.mu * n) < 1e-12 * n
        # and the slide goes against the holding force
        assert tr.slip_dir == (-1 if f > 0 else 1)
        checked += 1
    assert checked >= 8


def test_no_chattering() -> None:
    seen: list[float] = []
    rig = LineRig(P, on_transition=lambda tr: seen.append(tr.t_s))
    st = rig.advance(20.0, 1.0)
    revolutions = st.phi_rad / (2 * math.pi)
    assert len(seen) / revolutions < 4.5
    gaps = [b - a for a, b in pairwise(seen[1:])]
    assert min(gaps) > 1e-3


def test_stick_time_matches_samples(fine_run: Trajectory) -> None:
    share = sum(1 for m in fine_run.mode if m is Mode.STICK) / len(fine_run.mode)
    assert fine_run.stick_share == pytest.approx(share, abs=0.01)
    assert 0.3 < fine_run.stick_share < 0.8
