"""The motor law (eq. 4 and its duty form) and the encoder quantiser."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from eccbridge.errors import UsageError
from sim_backend.model.encoder import Encoder
from sim_backend.model.motor import (
    check_duty,
    dc_torque_n_m,
    no_load_speed_rad_s,
    paper_torque_n_m,
)
from sim_backend.model.params import Params

P = Params()


@given(st.floats(min_value=0.0, max_value=100.0))
def test_duty_one_is_eq_4_for_forward_speed(omega: float) -> None:
    assert dc_torque_n_m(P, 1.0, omega) == pytest.approx(paper_torque_n_m(P, omega), abs=1e-15)


@given(st.floats(min_value=-1.0, max_value=1.0), st.floats(min_value=-100.0, max_value=100.0))
def test_duty_law_is_odd(duty: float, omega: float) -> None:
    assert dc_torque_n_m(P, -duty, -omega) == -dc_torque_n_m(P, duty, omega)


def test_eq_4_differs_for_backward_speed() -> None:
    # eq. (4) with |omega| brakes a backward wheel less than the back-EMF law does
    assert paper_torque_n_m(P, -5.0) < dc_torque_n_m(P, 1.0, -5.0)


def test_no_load_speed() -> None:
    w = no_load_speed_rad_s(P, 0.5)
    assert dc_torque_n_m(P, 0.5, w) == pytest.approx(0.0, abs=1e-15)
    assert no_load_speed_rad_s(Params(k_n_m_s=0.0), 1.0) == math.inf


@pytest.mark.parametrize("bad", [1.5, -1.01, math.nan, math.inf, "1", True])
def test_bad_duty(bad: object) -> None:
    with pytest.raises(UsageError, match="duty"):
        check_duty(bad)  # type: ignore[arg-type]


def test_encoder_counts_revolutions() -> None:
    enc = Encoder(360)
    assert enc.counts(0.0) == 0
    assert enc.counts(2 * math.pi * 3 + 1e-9) == 1080
    assert enc.counts(-1e-9) == -1
    assert enc.counts(math.radians(10.5)) == 10


@given(st.integers(min_value=1, max_value=100_000), st.floats(min_value=-1e3, max_value=1e3))
def test_encoder_quantisation_error_below_one_count(cpr: int, phi: float) -> None:
    enc = Encoder(cpr)
    n = enc.counts(phi)
    assert abs(enc.angle_rad(n) - phi) <= 0.5 * enc.resolution_rad * (1 + 1e-9) + 1e-12


@given(st.floats(min_value=-50.0, max_value=50.0), st.floats(min_value=1e-6, max_value=1.0))
def test_encoder_monotonic(phi: float, dphi: float) -> None:
    enc = Encoder(1440)
    assert enc.counts(phi + dphi) >= enc.counts(phi)
    rev = Encoder(1440, reversed=True)
    assert rev.counts(phi + dphi) <= rev.counts(phi)


def test_encoder_zero_offset() -> None:
    enc = Encoder(100, zero_rad=1.0)
    assert enc.counts(1.0) == 0


@pytest.mark.parametrize("bad", [0, -4, 2.5, True])
def test_encoder_rejects_bad_cpr(bad: object) -> None:
    with pytest.raises(UsageError, match="counts per revolution"):
        Encoder(bad)  # type: ignore[arg-type]
