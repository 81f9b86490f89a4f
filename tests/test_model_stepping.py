"""The stepping API the simulated device uses: short advances, duty changes, exposed state."""

from __future__ import annotations

import pytest

from sim_backend.model import equations as eq
from sim_backend.model.line import LineRig, Mode, RigState, TransitionKind, simulate
from sim_backend.model.params import Params

P = Params()


def test_one_ms_advances_match_one_long_advance() -> None:
    short = LineRig(P)
    for _ in range(3000):
        short.advance(1e-3, 1.0)
    long = LineRig(P)
    long.advance(3.0, 1.0)
    a, b = short.state, long.state
    assert a.t_s == pytest.approx(3.0, abs=1e-12)
    assert abs(a.x_m - b.x_m) < 1e-8
    assert abs(a.phi_rad - b.phi_rad) < 1e-7
    assert a.mode == b.mode
    assert short.transition_count == long.transition_count


def test_quiet_millisecond_costs_one_step() -> None:
    rig = LineRig(P)
    rig.advance(0.3, 1.0)  # in the long stick phase of the first revolution
    assert rig.mode is Mode.STICK
    steps, count = rig.steps, rig.transition_count
    for _ in range(50):
        rig.advance(1e-3, 1.0)
    assert rig.transition_count == count
    assert rig.steps - steps == 50
    assert rig.rejected == 0 or rig.rejected < rig.steps


def test_advance_zero_changes_nothing() -> None:
    rig = LineRig(P)
    rig.advance(0.5, 1.0)
    before = rig.state
    assert rig.advance(0.0, 1.0) == before


def test_duty_step_breaks_stick_at_once() -> None:
    seen = []
    rig = LineRig(P, on_transition=seen.append)
    rig.advance(0.2, 0.0)  # wheel hangs still: no holding force needed
    assert rig.mode is Mode.STICK and not seen
    rig.advance(1e-3, 1.0)  # full torque at rest: M0/a exceeds mu*N, the case slides at once
    assert seen[0].kind is TransitionKind.STICK_TO_SLIP
    assert seen[0].t_s == pytest.approx(0.2, abs=1e-15)
    assert seen[0].slip_dir == -1


def test_slip_state_from_input_velocity() -> None:
    rig = LineRig(P, RigState(v_m_s=0.1, omega_rad_s=10.0))
    st = rig.advance(1e-3, 1.0)
    assert st.mode is Mode.SLIP and st.slip_dir == 1 and st.v_m_s > 0


def test_forces_match_the_equations() -> None:
    rig = LineRig(P)
    rig.advance(0.3, 1.0)
    st, fo = rig.state, rig.forces()
    torque = P.M0_n_m - P.k_n_m_s * st.omega_rad_s
    pdd = eq.stick_phiddot(P, st.phi_rad, torque)
    assert st.mode is Mode.STICK
    assert fo.M_n_m == pytest.approx(torque)
    assert fo.phiddot_rad_s2 == pytest.approx(pdd)
    assert fo.N_n == pytest.approx(eq.normal_force(P, st.phi_rad, st.omega_rad_s, pdd))
    assert fo.F_n == pytest.approx(eq.stick_friction(P, st.phi_rad, st.omega_rad_s, pdd))
    assert abs(fo.F_n) <= P.mu * fo.N_n
    # at another duty the same state needs other forces
    assert rig.forces(0.0).M_n_m == pytest.approx(-P.k_n_m_s * st.omega_rad_s)


def test_duty_schedule_independent_of_chunking() -> None:
    # A 1 kHz controller switching between two duties every 250 ms gives the same motion as
    # advancing each 250 ms block in one call.
    def duty(block: int) -> float:
        return 1.0 if block % 2 == 0 else 0.85

    fine = LineRig(P)
    for i in range(3000):
        fine.advance(1e-3, duty(i // 250))
    coarse = LineRig(P)
    for b in range(12):
        coarse.advance(0.25, duty(b))
    a, c = fine.state, coarse.state
    assert a.t_s == pytest.approx(3.0, abs=1e-12)
    assert abs(a.x_m - c.x_m) < 1e-8
    assert abs(a.phi_rad - c.phi_rad) < 1e-7
    assert abs(a.x_m) > 0.01
    assert fine.transition_count == coarse.transition_count


def test_run_samples_on_the_grid() -> None:
    tr = simulate(P, 1.0, rate_hz=250.0)
    assert len(tr.t_s) == 251
    assert tr.t_s[0] == 0.0 and tr.t_s[-1] == pytest.approx(1.0)
    assert all(b > a for a, b in zip(tr.t_s, tr.t_s[1:], strict=False))
    assert {m for m in tr.mode} == {Mode.STICK, Mode.SLIP}
    # samples come from the dense output: they agree with stepping to the same instant
    rig = LineRig(P)
    st = rig.advance(tr.t_s[137], 1.0)
    assert tr.x_m[137] == pytest.approx(st.x_m, abs=1e-8)
    assert tr.phi_rad[137] == pytest.approx(st.phi_rad, abs=1e-7)
