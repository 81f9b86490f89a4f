"""Physical parameters of the single-eccentric model (paper, section 3, Table 3).

One frozen dataclass holds every constant of eqs. (1)-(7) in SI units, with the unit in each name.
The defaults are the paper's Table 3. Values come from three places, in increasing precedence:
the defaults, a TOML file (``NAME = number`` lines) and ``NAME=VALUE`` overrides; every path runs
the same validation, so a bad value is reported once, with its name, whatever its origin.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Callable, Collection, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from eccbridge.errors import UsageError

FieldSpec = dict[str, tuple[str, str, float, bool]]
"""name -> (unit, description, lower bound, whether the bound itself is allowed)."""


_SPEC: FieldSpec = {
    "m_kg": ("kg", "mass of the case without the eccentric", 0.0, False),
    "m1_kg": ("kg", "mass of the eccentric (point mass of the pendulum)", 0.0, False),
    "a_m": ("m", "eccentricity: reduced length of the pendulum", 0.0, False),
    "mu": ("-", "Coulomb friction coefficient between feet and plane", 0.0, True),
    "g_m_s2": ("m/s^2", "acceleration of gravity", 0.0, False),
    "M0_n_m": ("N*m", "motor stall torque at full duty, eq. (4)", 0.0, True),
    "k_n_m_s": ("N*m*s/rad", "motor torque loss per unit speed, eq. (4)", 0.0, True),
}


def validate_fields(instance: object, spec: FieldSpec) -> None:
    """Check a frozen parameter dataclass against ``spec`` and normalise its numbers to float.

    Shared by every parameter set of the simulated rig, so that a bad value reads the same
    whichever set it belongs to.
    """
    for name, (unit, _desc, low, inclusive) in spec.items():
        value = getattr(instance, name)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise UsageError(f"parameter {name} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise UsageError(f"parameter {name} must be finite, got {value}")
        if value < low or (value == low and not inclusive):
            rel = ">=" if inclusive else ">"
            unit_text = "" if unit == "-" else f" {unit}"
            raise UsageError(f"parameter {name} must be {rel} {low:g}{unit_text}, got {value:g}")
        # Normalise ints from TOML or callers so that arithmetic and repr stay float.
        object.__setattr__(instance, name, float(value))


@dataclass(frozen=True, slots=True)
class Params:
    """The constants of eqs. (1)-(7); defaults are the paper's Table 3.

    Table 3 gives k as 0.020 "N*m*s"; since it multiplies an angular speed in rad/s, it is read
    here as N*m*s/rad.
    """

    m_kg: float = 1.325
    m1_kg: float = 0.5
    a_m: float = 0.06
    mu: float = 0.3
    g_m_s2: float = 9.8
    M0_n_m: float = 0.341
    k_n_m_s: float = 0.020

    def __post_init__(self) -> None:
        validate_fields(self, _SPEC)

    @staticmethod
    def names() -> tuple[str, ...]:
        """The parameter names, in Table 3's order."""
        return tuple(_SPEC)

    @staticmethod
    def describe(name: str) -> tuple[str, str]:
        """``(unit, description)`` of one parameter, for help texts and documents."""
        unit, desc, _low, _inc = _SPEC[name]
        return unit, desc

    def with_values(self, values: Mapping[str, float]) -> Params:
        """A copy with some values replaced; unknown names are a :class:`UsageError`."""
        for name in values:
            _check_name(name)
        return dataclasses.replace(self, **values)

    def with_overrides(self, items: Iterable[str]) -> Params:
        """A copy with ``NAME=VALUE`` strings applied in order (as from ``--param``)."""
        values: dict[str, float] = {}
        for item in items:
            name, sep, text = item.partition("=")
            name = name.strip()
            if not sep or not name:
                raise UsageError(f"expected NAME=VALUE, got {item!r}")
            _check_name(name)
            values[name] = _parse_number(name, text.strip())
        return self.with_values(values)

    def with_toml(self, path: str | Path) -> Params:
        """A copy with the values of a TOML file of top-level ``NAME = number`` lines."""
        return self.with_values(read_toml_values(path, _SPEC, _unknown))

    @classmethod
    def from_sources(
        cls, toml_path: str | Path | None = None, overrides: Iterable[str] = ()
    ) -> Params:
        """Table 3, then the TOML file (if any), then the overrides."""
        params = cls()
        if toml_path is not None:
            params = params.with_toml(toml_path)
        return params.with_overrides(overrides)

    def as_dict(self) -> dict[str, float]:
        """The values by name, in Table 3's order."""
        return {name: getattr(self, name) for name in _SPEC}


def read_toml_values(
    path: str | Path, names: Collection[str], unknown: Callable[[str], str]
) -> dict[str, float]:
    """The ``NAME = number`` lines of a TOML parameter file, each name one of ``names``.

    ``unknown(name)`` words the error for a name not in ``names``; every error is one
    :class:`UsageError` naming the file.
    """
    path = Path(path)
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except OSError as exc:
        raise UsageError(f"cannot read parameter file {path}: {exc.strerror}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"parameter file {path} is not valid TOML: {exc}") from exc
    values: dict[str, float] = {}
    for name, value in data.items():
        if name not in names:
            raise UsageError(f"parameter file {path}: {unknown(name)}")
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise UsageError(f"parameter file {path}: {name} must be a number, got {value!r}")
        values[name] = float(value)
    return values


def _unknown(name: str) -> str:
    return f"unknown parameter {name!r} (known: {', '.join(_SPEC)})"


def _check_name(name: str) -> None:
    if name not in _SPEC:
        raise UsageError(_unknown(name))


def _parse_number(name: str, text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise UsageError(f"parameter {name}: {text!r} is not a number") from None
