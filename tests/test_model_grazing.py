"""A slide that only grazes the friction cone is still found (no sign change at step ends).

Scenario: a stiff motor (large k) keeps the wheel's speed nearly constant, tuned so that the
holding force exceeds mu*N for only a tiny fraction of a revolution. Whether and where the cone
is left is established independently: scipy integrates the stick phase alone (no events) and
the switching function mu*N - |F| is sampled on a fine grid.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from test_model_reference import stick_solve

from sim_backend.model.line import LineRig, RigState, TransitionKind
from sim_backend.model.params import Params

P = Params(k_n_m_s=0.2, M0_n_m=2.8)
DUTY = 0.83626337571  # scenario parameter: just above the duty at which the case starts to slide
OMEGA0 = DUTY * P.M0_n_m / P.k_n_m_s
T_END = 1.2


def _cone_margin_on_grid() -> tuple[np.ndarray, np.ndarray]:
    def rhs(_t: float, y: np.ndarray) -> list[float]:
        return [y[1], stick_solve(P, y[0], y[1], DUTY)[0]]

    sol = solve_ivp(
        rhs, (0.0, T_END), [0.0, OMEGA0], method="DOP853", rtol=1e-12, atol=1e-12,
        dense_output=True,
    )  # fmt: skip
    t = np.linspace(0.0, T_END, 240_001)
    ph, om = sol.sol(t)
    # eq. (1) with the case held still, vectorised (spot-checked against stick_solve below)
    a1, j = P.m1_kg * P.a_m, P.m1_kg * P.a_m**2
    pdd = (DUTY * P.M0_n_m - P.k_n_m_s * om - a1 * P.g_m_s2 * np.sin(ph)) / j
    n = (P.m_kg + P.m1_kg) * P.g_m_s2 + a1 * (pdd * np.sin(ph) + om**2 * np.cos(ph))
    f = a1 * (pdd * np.cos(ph) - om**2 * np.sin(ph))
    for i in (0, 1234, 100_000):
        assert stick_solve(P, ph[i], om[i], DUTY)[1:] == pytest.approx((n[i], f[i]), rel=1e-12)
    return t, P.mu * n - np.abs(f)


def test_grazing_slide_is_found() -> None:
    t, margin = _cone_margin_on_grid()
    outside = t[margin < 0.0]
    assert outside.size > 0, "scenario: the cone must be left somewhere"
    t_cross = float(outside[0])
    # it is a graze: shallow and brief
    assert -1e-4 < margin.min() < 0.0
    first_episode = outside[outside < t_cross + 0.05]
    width = float(first_episode[-1] - first_episode[0])
    assert width < 5e-4

    seen = []
    rig = LineRig(P, RigState(omega_rad_s=OMEGA0), on_transition=seen.append)
    rig.advance(T_END, DUTY)
    assert seen, "the graze was stepped over"
    assert seen[0].kind is TransitionKind.STICK_TO_SLIP
    assert seen[0].t_s == pytest.approx(t_cross, abs=2 * T_END / 240_000)
    # and the production steps are far longer than the episode, so only the dip test found it
    assert T_END / rig.steps > 10 * width
