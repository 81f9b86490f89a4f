"""The integrator core (sim_backend.model.dopri): step, dense output, control, roots, events.

Checked against closed-form solutions: the harmonic oscillator ``y'' = -y`` (exact solution
``cos t``), the linear ``y' = -y`` and a constant drift; the step's order, the continuous
extension's, the controller's rules, the root finder and event location with and without the
switching function's slope.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from functools import partial

import pytest

from sim_backend.model.dopri import (
    Step,
    StepControl,
    Vec,
    dopri_step,
    find_dip,
    illinois,
    integrate_plain,
    locate,
    stepper,
)
from sim_backend.model.errors import ModelError


def oscillator(_t: float, y: Vec) -> Vec:
    return [y[1], -y[0]]


def tol_1e8(_y0: Vec, _y1: Vec) -> list[float]:
    return [1e-8, 1e-8]


def exact(t: float) -> list[float]:
    return [math.cos(t), -math.sin(t)]


def step_from(t: float, h: float) -> Step:
    y = exact(t)
    return dopri_step(oscillator, t, y, h, oscillator(t, y), tol_1e8)


def test_the_step_is_fifth_order_and_its_estimate_fourth() -> None:
    errs, ests = [], []
    for h in (0.2, 0.1, 0.05):
        st = step_from(0.3, h)
        errs.append(max(abs(a - b) for a, b in zip(st.y, exact(0.3 + h), strict=True)))
        ests.append(st.err * 1e-8)  # the estimate, back in units of y
    # local error O(h**6), the embedded estimate O(h**5)
    for e0, e1 in itertools.pairwise(errs):
        assert 2.0**5.5 < e0 / e1 < 2.0**6.5
    for e0, e1 in itertools.pairwise(ests):
        assert 2.0**4.5 < e0 / e1 < 2.0**5.5
    assert errs[-1] < 1e-11


def test_continuous_extension_is_fourth_order_and_ends_at_the_step() -> None:
    st = step_from(0.3, 0.1)
    assert st.at(0.1) == pytest.approx(st.y, abs=1e-15)
    assert st.at(0.0) == st.y0
    worst = max(
        abs(a - b)
        for tau in (0.02, 0.05, 0.08)
        for a, b in zip(st.at(tau), exact(0.3 + tau), strict=True)
    )
    assert worst < 1e-8  # O(h**5) locally, h = 0.1
    assert st.component_at(1, 0.05) == st.at(0.05)[1]


def test_a_component_with_zero_derivative_stays_bit_for_bit() -> None:
    def f(_t: float, y: Vec) -> Vec:
        return [0.0, y[2], -y[1]]

    y = [0.1 + 0.2, 1.0, 0.0]  # 0.30000000000000004: any rounding would show
    st = dopri_step(f, 0.0, y, 0.37, f(0.0, y), lambda a, b: [1e-8] * 3)
    assert st.y[0] == y[0] and st.at(0.2)[0] == y[0]


def test_projection_puts_the_end_on_the_constraint() -> None:
    def onto_circle(y: Vec) -> None:
        r = math.hypot(y[0], y[1])
        y[0], y[1] = y[0] / r, y[1] / r

    y = [1.0, 0.0]

    def f(_t: float, yy: Vec) -> Vec:
        return [-yy[1], yy[0]]

    st = dopri_step(f, 0.0, y, 0.5, f(0.0, y), tol_1e8, onto_circle)
    assert math.hypot(*st.y) == pytest.approx(1.0, abs=2e-16)
    assert math.hypot(*st.at(0.25)) == pytest.approx(1.0, abs=2e-16)
    assert st.k7 == f(0.5, st.y)  # the last stage is taken on the constraint


def _tolerance(n: int, _y0: Vec, _y1: Vec) -> list[float]:
    return [1e-8] * n


def test_steppers_of_every_size_agree_and_time_enters() -> None:
    def f(t: float, y: Vec) -> Vec:
        return [math.cos(t) for _ in y]  # y_i = sin t exactly, from y_i(0) = 0

    for n in (1, 3, 10):
        st = stepper(n)(f, 0.0, [0.0] * n, 0.1, f(0.0, [0.0] * n), partial(_tolerance, n), None)
        assert st.y == pytest.approx([math.sin(0.1)] * n, abs=1e-12)
    assert stepper(3) is stepper(3)


def test_nan_makes_the_error_nan() -> None:
    def f(t: float, y: Vec) -> Vec:
        return [math.nan if t > 0.5 else 1.0, 0.0]  # NaN in the later stages

    st = dopri_step(f, 0.0, [0.0, 0.0], 1.0, f(0.0, [0.0, 0.0]), tol_1e8)
    assert st.err != st.err and not st.err <= 1.0


def test_controller_rules() -> None:
    c = StepControl(1e-3, 0.01)
    assert c.accepted(1e-3, 1e-14) == pytest.approx(5e-3)  # tiny error: the growth cap
    assert c.accepted(5e-3, 1e-14) == 0.01  # the largest step
    assert c.accepted(1e-3, 1.0) < 1e-3  # at the tolerance: a little shorter (safety 0.9)
    # a step cut short at an advance's end does not shrink the next one
    assert c.accepted(1e-4, 0.5, h_wanted=2e-3) == 2e-3
    assert c.rejected(1e-3, 1e6, 0.0) == pytest.approx(2e-4)  # shrink at most by 5
    assert c.rejected(1e-3, float("nan"), 0.0) == pytest.approx(2e-4)
    assert 2e-4 < c.rejected(1e-3, 2.0, 0.0) < 1e-3
    with pytest.raises(ModelError, match=r"step size underflow at t = 3\.000000 s"):
        c.rejected(1e-15, 1e6, 3.0)


def test_pi_control_remembers_the_last_error() -> None:
    # Gustafsson's PI: an error that fell since the last step lets the step grow more than a
    # steady one (err_old**0.04), where a pure I controller would give both the same
    a, b = StepControl(1e-3, 1.0), StepControl(1e-3, 1.0)
    a.accepted(1e-3, 1e-4)
    b.accepted(1e-3, 0.9)
    grown_a, grown_b = a.accepted(1e-3, 0.1), b.accepted(1e-3, 0.1)
    assert grown_b > grown_a
    assert grown_b / grown_a == pytest.approx((0.9 / 1e-4) ** 0.04)


def test_integrate_plain_follows_the_oscillator_in_short_chunks() -> None:
    c = StepControl(1e-3, 0.1)
    step = stepper(2)
    y, k = [1.0, 0.0], None
    for i in range(2000):  # 2 s in 1 ms advances
        y, k = integrate_plain(step, oscillator, i * 1e-3, y, (i + 1) * 1e-3, tol_1e8, c, k)
    assert y == pytest.approx(exact(2.0), abs=1e-8)
    assert c.h > 1e-3  # the step size it would take, kept across the chunks


def test_illinois_brackets_the_root() -> None:
    lo, flo, hi, fhi = illinois(math.cos, 0.0, 1.0, 3.0, math.cos(3.0), 1e-14)
    assert flo > 0.0 >= fhi and hi - lo <= 1e-14
    assert hi == pytest.approx(math.pi / 2, abs=1e-14)
    # f == 0 ends it at once
    assert illinois(lambda x: 0.0, 0.0, 1.0, 2.0, -1.0, 1e-12)[2] == 1.0


@pytest.mark.parametrize("with_slope", [False, True])
def test_locate_ends_just_past_the_root(with_slope: bool) -> None:
    # the oscillator's position reaches 0.2 at t = acos(0.2); one full step straddles it
    t0, h = 1.32, 0.1
    y0 = exact(t0)
    k1 = oscillator(t0, y0)

    def trial(hh: float) -> Step:
        return dopri_step(oscillator, t0, y0, hh, k1, tol_1e8)

    def g(y: Vec) -> float:
        return y[0] - 0.2

    full = trial(h)
    assert g(full.y) <= 0.0 < g(y0)
    calls = []

    def counted(hh: float) -> Step:
        calls.append(hh)
        return trial(hh)

    slope = (lambda r: r.k7[0]) if with_slope else None
    ev = locate(g, counted, full, g(y0), slope=slope)
    assert g(ev.y) <= 0.0
    assert g(trial(ev.h - 1e-14).y) > 0.0  # just past: a little earlier it has not happened
    assert t0 + ev.h == pytest.approx(math.acos(0.2), abs=1e-9)  # to the step's accuracy
    assert len(calls) <= (4 if with_slope else 10)


def test_locate_inside_a_shorter_bracket() -> None:
    t0, y0 = 0.95, exact(0.95)

    def trial(hh: float) -> Step:
        return dopri_step(oscillator, t0, y0, hh, oscillator(t0, y0), tol_1e8)

    full, top = trial(0.2), trial(0.15)

    def g(y: Vec) -> float:
        return y[0] - 0.5  # cos t = 0.5 at t = pi/3 < 1.1

    ev = locate(g, trial, full, g(y0), hi=top)
    assert t0 + ev.h == pytest.approx(math.pi / 3, abs=1e-9) and g(ev.y) <= 0.0


Pair = tuple[float, float]
Triple = tuple[float, float, Step]


def _parabola(depth: float, y: float) -> Pair:
    return (y - 0.5) ** 2 - depth, 2.0 * (y - 0.5)


def test_find_dip_finds_a_graze_and_only_a_graze() -> None:
    # y' = 1 from 0: g = (y - 0.5)**2 - depth dips below 0 around t = 0.5 only if depth > 0
    def f(_t: float, y: Vec) -> Vec:
        return [1.0]

    def trial(hh: float) -> Step:
        return dopri_step(f, 0.0, [0.0], hh, [1.0], lambda a, b: [1e-8])

    full = trial(1.0)
    for depth, found in ((1e-4, True), (-1e-4, False)):
        g = partial(_parabola, depth)

        def on_extension(tau: float, g: Callable[[float], tuple[float, float]] = g) -> Pair:
            return g(full.at(tau)[0])

        def on_step(tau: float, g: Callable[[float], tuple[float, float]] = g) -> Triple:
            st = trial(tau)
            value, slope = g(st.y[0])
            return value, slope, st

        ends = g(0.0), g(1.0)
        dip = find_dip(
            1.0, ends[0][0], ends[1][0], ends[0][1], ends[1][1], on_extension, on_step
        )  # fmt: skip
        assert (dip is not None) is found
        if dip is not None:
            assert g(dip.y[0])[0] <= 0.0 and abs(dip.h - 0.5) < 1e-2
