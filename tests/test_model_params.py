"""Parameters: Table 3 defaults, validation with clear messages, TOML and NAME=VALUE loading."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from eccbridge.errors import UsageError
from sim_backend.model.params import Params


def test_defaults_are_table_3() -> None:
    p = Params()
    # Table 3 of the paper, typed in from the paper, not from the code.
    assert (p.a_m, p.m_kg, p.m1_kg, p.mu, p.g_m_s2, p.M0_n_m, p.k_n_m_s) == (
        0.06, 1.325, 0.5, 0.3, 9.8, 0.341, 0.020,
    )  # fmt: skip
    # Table 1's total weight is case plus wheels
    assert p.m_kg + p.m1_kg == pytest.approx(1.825)


def test_frozen() -> None:
    p = Params()
    with pytest.raises(AttributeError):
        p.mu = 0.5  # type: ignore[misc]


@pytest.mark.parametrize(
    ("name", "value", "fragment"),
    [
        ("m_kg", -1.0, "m_kg must be > 0"),
        ("m_kg", 0.0, "m_kg must be > 0"),
        ("m1_kg", -0.5, "m1_kg must be > 0"),
        ("a_m", -0.06, "a_m must be > 0"),
        ("mu", -0.1, "mu must be >= 0"),
        ("g_m_s2", 0.0, "g_m_s2 must be > 0"),
        ("M0_n_m", -1.0, "M0_n_m must be >= 0"),
        ("k_n_m_s", -0.02, "k_n_m_s must be >= 0"),
        ("mu", math.nan, "mu must be finite"),
        ("a_m", math.inf, "a_m must be finite"),
    ],
)
def test_invalid_values_are_usage_errors(name: str, value: float, fragment: str) -> None:
    with pytest.raises(UsageError, match=fragment):
        Params(**{name: value})


def test_non_numbers_rejected() -> None:
    with pytest.raises(UsageError, match="must be a number"):
        Params(mu="0.3")  # type: ignore[arg-type]
    with pytest.raises(UsageError, match="must be a number"):
        Params(mu=True)


def test_zero_friction_and_free_motor_allowed() -> None:
    p = Params(mu=0, k_n_m_s=0, M0_n_m=0)
    assert p.mu == 0.0 and isinstance(p.mu, float)


@given(st.sampled_from(Params.names()), st.floats(min_value=1e-6, max_value=1e3))
def test_overrides_set_exactly_one_value(name: str, value: float) -> None:
    p = Params().with_overrides([f"{name}={value!r}"])
    assert getattr(p, name) == value
    for other in Params.names():
        if other != name:
            assert getattr(p, other) == getattr(Params(), other)


def test_override_errors() -> None:
    with pytest.raises(UsageError, match="unknown parameter 'mass'"):
        Params().with_overrides(["mass=1"])
    with pytest.raises(UsageError, match="expected NAME=VALUE"):
        Params().with_overrides(["m_kg"])
    with pytest.raises(UsageError, match="'heavy' is not a number"):
        Params().with_overrides(["m_kg=heavy"])
    with pytest.raises(UsageError, match="m_kg must be > 0"):
        Params().with_overrides(["m_kg=-2"])


def test_later_override_wins() -> None:
    assert Params().with_overrides(["mu=0.1", "mu=0.2"]).mu == 0.2


def test_toml_loading_and_precedence(tmp_path: Path) -> None:
    f = tmp_path / "rig.toml"
    f.write_text("mu = 0.52\nm_kg = 2\n", encoding="utf-8")
    p = Params.from_sources(f, ["m_kg=3.5"])
    assert p.mu == 0.52
    assert p.m_kg == 3.5  # the override beats the file
    assert Params.from_sources(f).m_kg == 2.0


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("mu = [", "not valid TOML"),
        ("friction = 0.3\n", "unknown parameter 'friction'"),
        ('mu = "high"\n', "mu must be a number"),
        ("mu = true\n", "mu must be a number"),
        ("[table]\nmu = 0.3\n", "unknown parameter 'table'"),
        ("mu = -0.3\n", "mu must be >= 0"),
    ],
)
def test_bad_toml(tmp_path: Path, text: str, fragment: str) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(text, encoding="utf-8")
    with pytest.raises(UsageError, match=fragment):
        Params().with_toml(f)


def test_missing_toml(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="cannot read parameter file"):
        Params().with_toml(tmp_path / "nope.toml")


def test_describe_has_units() -> None:
    for name in Params.names():
        unit, desc = Params.describe(name)
        assert unit and desc
    assert Params.describe("k_n_m_s")[0] == "N*m*s/rad"
