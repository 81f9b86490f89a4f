"""An independent reference for the line model, and the production integrator checked against it.

The reference shares nothing with ``sim_backend.model.line`` but the parameter dataclass: it
writes the Lagrange equations (1) with N (and, in stick, F) as unknowns of a 3x3 linear system
solved by numpy, instead of the paper's closed-form Delta formulas (6)-(7), and integrates each
contact phase with scipy's ``solve_ivp`` (DOP853 by default), restarting at terminal events that
scipy locates on its dense output. The benchmark imports :func:`reference_run` from here too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sim_backend.model.line import LineRig, Mode, TransitionKind
from sim_backend.model.params import Params


def _torque(p: Params, duty: float, omega: float) -> float:
    return duty * p.M0_n_m - p.k_n_m_s * omega


def slip_solve(p: Params, phi: float, omega: float, duty: float, s: int) -> tuple[float, ...]:
    """(vdot, phiddot, N) from eq. (1) while sliding with sign s: F = -mu*s*N."""
    mt, a1, j = p.m_kg + p.m1_kg, p.m1_kg * p.a_m, p.m1_kg * p.a_m**2
    sn, cs = math.sin(phi), math.cos(phi)
    # rows: d/dt dT/dxdot = F ; d/dt dT/dydot = N - (m+m1) g with y fixed ; phi equation
    mat = np.array(
        [
            [mt, a1 * cs, p.mu * s],
            [0.0, a1 * sn, -1.0],
            [a1 * cs, j, 0.0],
        ]
    )
    rhs = np.array(
        [
            a1 * omega**2 * sn,
            -mt * p.g_m_s2 - a1 * omega**2 * cs,
            _torque(p, duty, omega) - a1 * p.g_m_s2 * sn,
        ]
    )
    vdot, phiddot, n = np.linalg.solve(mat, rhs)
    return float(vdot), float(phiddot), float(n)


def stick_solve(p: Params, phi: float, omega: float, duty: float) -> tuple[float, ...]:
    """(phiddot, N, F) from eq. (1) with the case held still (xddot = 0, F unknown)."""
    mt, a1, j = p.m_kg + p.m1_kg, p.m1_kg * p.a_m, p.m1_kg * p.a_m**2
    sn, cs = math.sin(phi), math.cos(phi)
    mat = np.array(
        [
            [a1 * cs, 0.0, -1.0],
            [a1 * sn, -1.0, 0.0],
            [j, 0.0, 0.0],
        ]
    )
    rhs = np.array(
        [
            a1 * omega**2 * sn,
            -mt * p.g_m_s2 - a1 * omega**2 * cs,
            _torque(p, duty, omega) - a1 * p.g_m_s2 * sn,
        ]
    )
    phiddot, n, f = np.linalg.solve(mat, rhs)
    return float(phiddot), float(n), float(f)


@dataclass
class RefResult:
    t: float
    x: float
    v: float
    phi: float
    omega: float
    stick_time: float
    transitions: list[tuple[float, str]] = field(default_factory=list)


def reference_run(
    p: Params,
    duration: float,
    duty: float = 1.0,
    method: str = "DOP853",
    rtol: float = 1e-12,
    atol: float = 1e-14,
) -> RefResult:
    """Integrate from rest at phi = 0 for ``duration`` seconds, phase by phase."""
    t, x, v, phi, omega = 0.0, 0.0, 0.0, 0.0, 0.0
    stick_time = 0.0
    transitions: list[tuple[float, str]] = []

    def at_rest_mode() -> int:
        _pdd, n, f = stick_solve(p, phi, omega, duty)
        assert n > 0.0
        if abs(f) <= p.mu * n:
            return 0
        return -1 if f > 0.0 else 1

    s = at_rest_mode()
    if s != 0:
        transitions.append((t, "stick->slip"))
    while t < duration:
        if s == 0:

            def rhs_stick(_t: float, y: np.ndarray) -> list[float]:
                pdd, _n, _f = stick_solve(p, y[0], y[1], duty)
                return [y[1], pdd]

            def ev_plus(_t: float, y: np.ndarray) -> float:
                _pdd, n, f = stick_solve(p, y[0], y[1], duty)
                return p.mu * n - f

            def ev_minus(_t: float, y: np.ndarray) -> float:
                _pdd, n, f = stick_solve(p, y[0], y[1], duty)
                return p.mu * n + f

            for ev in (ev_plus, ev_minus):
                ev.terminal = True  # type: ignore[attr-defined]
                ev.direction = -1  # type: ignore[attr-defined]
            sol = solve_ivp(
                rhs_stick, (t, duration), [phi, omega], method=method, rtol=rtol, atol=atol,
                events=[ev_plus, ev_minus],
            )  # fmt: skip
            if sol.status == 1:
                which = 0 if sol.t_events[0].size else 1
                t_new = float(sol.t_events[which][0])
                phi, omega = (float(c) for c in sol.y_events[which][0])
                s = -1 if which == 0 else 1
                transitions.append((t_new, "stick->slip"))
            else:
                t_new = float(sol.t[-1])
                phi, omega = float(sol.y[0, -1]), float(sol.y[1, -1])
            stick_time += t_new - t
            t = t_new
            continue

        sgn = s

        def rhs_slip(_t: float, y: np.ndarray, sgn: int = sgn) -> list[float]:
            vd, pdd, _n = slip_solve(p, y[2], y[3], duty, sgn)
            return [y[1], vd, y[3], pdd]

        def ev_stop(_t: float, y: np.ndarray, sgn: int = sgn) -> float:
            return float(sgn * y[1])

        ev_stop.terminal = True  # type: ignore[attr-defined]
        ev_stop.direction = -1  # type: ignore[attr-defined]
        sol = solve_ivp(
            rhs_slip, (t, duration), [x, v, phi, omega], method=method, rtol=rtol, atol=atol,
            events=[ev_stop],
        )  # fmt: skip
        if sol.status == 1:
            t = float(sol.t_events[0][0])
            x, _v, phi, omega = (float(c) for c in sol.y_events[0][0])
            v = 0.0
            new_s = at_rest_mode()
            transitions.append((t, "slip->stick" if new_s == 0 else "reversal"))
            s = new_s
        else:
            t = float(sol.t[-1])
            x, v, phi, omega = (float(c) for c in sol.y[:, -1])
    return RefResult(t, x, v, phi, omega, stick_time, transitions)


# ---------------------------------------------------------------------------------- the tests

DURATION = 4.0


@pytest.fixture(scope="module")
def reference() -> RefResult:
    return reference_run(Params(), DURATION)


@pytest.fixture(scope="module")
def production() -> tuple[LineRig, list[tuple[float, str]]]:
    seen: list[tuple[float, str]] = []
    rig = LineRig(
        Params(), rtol=1e-11, atol=1e-13,
        on_transition=lambda tr: seen.append((tr.t_s, tr.kind.value)),
    )  # fmt: skip
    rig.advance(DURATION, 1.0)
    return rig, seen


def test_reference_closes_its_own_equations() -> None:
    # The two formulations of the reference agree with each other at a sliding state with v = 0.
    p = Params()
    pdd, n, f = stick_solve(p, 2.0, 15.0, 1.0)
    assert n > 0
    assert f == pytest.approx(p.m1_kg * p.a_m * (pdd * math.cos(2.0) - 225.0 * math.sin(2.0)))


def test_same_final_state(
    reference: RefResult, production: tuple[LineRig, list[tuple[float, str]]]
) -> None:
    st = production[0].state
    assert st.t_s == pytest.approx(reference.t, abs=1e-12)
    assert abs(st.x_m - reference.x) < 1e-8
    assert abs(st.phi_rad - reference.phi) < 1e-7
    assert abs(st.omega_rad_s - reference.omega) < 1e-6
    assert abs(st.v_m_s - reference.v) < 1e-7


def test_same_transitions(
    reference: RefResult, production: tuple[LineRig, list[tuple[float, str]]]
) -> None:
    seen = production[1]
    assert [k for _t, k in seen] == [k for _t, k in reference.transitions]
    assert len(seen) > 10
    worst = max(abs(a - b) for (a, _), (b, _) in zip(seen, reference.transitions, strict=True))
    assert worst < 1e-8


def test_same_stick_time(
    reference: RefResult, production: tuple[LineRig, list[tuple[float, str]]]
) -> None:
    assert production[0].stick_time_s == pytest.approx(reference.stick_time, abs=1e-8)
    assert 0.1 * DURATION < reference.stick_time < 0.9 * DURATION


def test_agrees_on_a_reversing_surface() -> None:
    # Low friction: slides also reverse without sticking, a different event sequence.
    p = Params(mu=0.1)
    ref = reference_run(p, 1.5, duty=1.0)
    seen: list[str] = []
    rig = LineRig(p, rtol=1e-11, atol=1e-13, on_transition=lambda tr: seen.append(tr.kind.value))
    st = rig.advance(1.5, 1.0)
    assert "reversal" in seen
    assert seen == [k for _t, k in ref.transitions]
    assert abs(st.x_m - ref.x) < 1e-8
    assert abs(st.phi_rad - ref.phi) < 1e-7


def test_slide_state_is_on_the_mode(production: tuple[LineRig, list[tuple[float, str]]]) -> None:
    rig = production[0]
    assert (rig.mode is Mode.STICK) == (rig.state.v_m_s == 0.0)
    assert TransitionKind.STICK_TO_SLIP.value in {k for _t, k in production[1]}
