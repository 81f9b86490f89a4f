"""The model's own limits end a run with a ModelError naming the time and the cause."""

from __future__ import annotations

import re

import pytest

from eccbridge.errors import UsageError
from sim_backend.model import equations as eq
from sim_backend.model.errors import ModelError
from sim_backend.model.line import LineRig, RigState
from sim_backend.model.params import Params
from sim_backend.model.prescribed import ConstantSpeed, PrescribedRig


def _time_in(message: str) -> float:
    m = re.search(r"t = ([0-9.]+) s", message)
    assert m is not None, message
    return float(m.group(1))


def test_lift_off_is_an_error_with_its_time() -> None:
    p = Params(M0_n_m=2.0)  # a strong motor spins the wheel fast enough to lift the case
    rig = LineRig(p)
    with pytest.raises(ModelError, match="lift off") as info:
        rig.advance(5.0, 1.0)
    msg = str(info.value)
    assert "eq. (2)" in msg
    t_fail = _time_in(msg)
    assert t_fail == pytest.approx(rig.t_s, abs=1e-6)
    # Just before the reported time the case was still on the plane, with little load left.
    before = LineRig(p)
    before.advance(rig.t_s - 1e-4, 1.0)
    n = before.forces().N_n
    assert 0.0 < n < 0.05 * (p.m_kg + p.m1_kg) * p.g_m_s2


def test_singular_sliding_equations_are_an_error() -> None:
    p = Params(m_kg=0.05, mu=2.0)
    assert eq.min_determinant_ratio(p) < 0.0
    rig = LineRig(p)
    with pytest.raises(ModelError, match=r"determinant Delta of eq\. \(7\)") as info:
        rig.advance(5.0, 1.0)
    msg = str(info.value)
    assert _time_in(msg) == pytest.approx(rig.t_s, abs=1e-6)
    m = re.search(r"in direction ([+-]1)", msg)
    assert m is not None
    # Delta for the named direction is not positive at the reported state (at most rounding)
    delta = eq.determinant(p, rig.state.phi_rad, int(m.group(1)))
    assert delta <= 1e-9 * p.m_kg * p.m1_kg * p.a_m**2


def test_table_3_stays_in_the_domain() -> None:
    rig = LineRig(Params())
    rig.advance(30.0, 1.0)
    assert rig.t_s == 30.0


def test_prescribed_lift_off() -> None:
    rig = PrescribedRig(Params(), ConstantSpeed(40.0))  # m1*a*w^2 > (m+m1)*g
    with pytest.raises(ModelError, match="lift off"):
        rig.advance(1.0)


def test_bad_stepping_input() -> None:
    rig = LineRig(Params())
    with pytest.raises(UsageError, match="dt_s"):
        rig.advance(-1e-3, 0.5)
    with pytest.raises(UsageError, match="duty"):
        rig.advance(1e-3, 1.5)
    with pytest.raises(UsageError, match="finite"):
        LineRig(Params(), RigState(x_m=float("nan")))
    with pytest.raises(UsageError, match="duration"):
        rig.run(0.0)
