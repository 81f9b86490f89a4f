"""Physical parameters of the simulated rig: one base for every parameter set, and Table 3's.

:class:`ParamSet` is the base of the three parameter sets (:class:`Params` here, the 1-D model's;
:class:`~sim_backend.model.planar_params.PlanarParams`; the fixed axle's
:class:`~sim_backend.device.axle.AxleParams`): each declares its fields once in a
:data:`FieldSpec` (unit, description, lower bound) and inherits validation, the override API and
the TOML reader, so a bad value reads the same whichever set it belongs to.

Values come from three places, in increasing precedence: the defaults, a TOML file
(``NAME = number`` lines) and :class:`Overrides` (``--param NAME=VALUE``, ``--mu``, or the query
of a ``sim://?mu=0.3`` URL). Overrides are numbers from the moment they are read: the command line
parses them with a click type, a URL's text is parsed once by :meth:`Overrides.parse`, and the
same object flows to the model (it is never turned back into text and parsed again).

:class:`Params` holds every constant of eqs. (1)-(7) in SI units, with the unit in each name;
its defaults are the paper's Table 3.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Self

from eccbridge.errors import UsageError

FieldSpec = dict[str, tuple[str, str, float, bool]]
"""name -> (unit, description, lower bound, whether the bound itself is allowed)."""


def parse_number(name: str, text: str) -> float:
    """The finite number ``text`` given for parameter ``name`` (one :class:`UsageError` else)."""
    try:
        value = float(text.strip())
    except ValueError:
        raise UsageError(f"parameter {name}: {text.strip()!r} is not a number") from None
    if not math.isfinite(value):
        raise UsageError(f"parameter {name} must be finite, got {text.strip()}")
    return value


def split_assignment(item: str) -> tuple[str, str]:
    """``NAME=VALUE`` -> ``(NAME, VALUE)`` (stripped); anything else is a :class:`UsageError`."""
    name, sep, text = item.partition("=")
    name = name.strip()
    if not sep or not name:
        raise UsageError(f"expected NAME=VALUE, got {item!r}")
    return name, text.strip()


@dataclass(frozen=True)
class Overrides(Mapping[str, float]):
    """Parameter values by name, already numbers.

    Built from numbers (:meth:`of`, the command line's parsed ``--param`` and ``--mu``, later
    ones winning as documented) or from text once (:meth:`parse`, a URL's query, whose repeated
    keys :func:`sim_backend.transports.options.from_items` refuses). :meth:`then` layers sources
    (a file, then the command line), later winning.
    """

    by_name: Mapping[str, float] = dataclasses.field(default_factory=dict)

    @classmethod
    def of(cls, pairs: Iterable[tuple[str, float]]) -> Overrides:
        """From ``(name, number)`` pairs, a later pair for a name replacing an earlier one."""
        values: dict[str, float] = {}
        for name, value in pairs:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise UsageError(f"parameter {name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise UsageError(f"parameter {name} must be finite, got {value}")
            values[name] = float(value)
        return cls(values)

    @classmethod
    def parse(cls, items: Iterable[tuple[str, str]]) -> Overrides:
        """From ``(name, text)`` pairs, each text parsed once into a number."""
        return cls.of((name, parse_number(name, text)) for name, text in items)

    @classmethod
    def parse_assignments(cls, items: Iterable[str]) -> Overrides:
        """From ``NAME=VALUE`` strings (the Python API's spelling of ``--param``)."""
        return cls.parse(split_assignment(item) for item in items)

    def then(self, later: Mapping[str, float]) -> Overrides:
        """These values with ``later``'s on top (a file's, then the command line's)."""
        return Overrides({**self.by_name, **later})

    def only(self, names: Iterable[str]) -> Overrides:
        """The values whose names are in ``names``."""
        keep = set(names)
        return Overrides({k: v for k, v in self.by_name.items() if k in keep})

    def __getitem__(self, name: str) -> float:
        return self.by_name[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self.by_name)

    def __len__(self) -> int:
        return len(self.by_name)


def validate_fields(instance: object, spec: FieldSpec) -> None:
    """Check a frozen parameter dataclass against ``spec`` and normalise its numbers to float."""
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


class ParamSet:
    """The base of the simulated rig's parameter sets (frozen, slotted dataclasses).

    A subclass sets :attr:`SPEC` (and :attr:`KIND`, the word its errors use) and declares its
    fields with their defaults; it inherits validation in ``__post_init__`` and everything below.
    """

    __slots__ = ()
    SPEC: ClassVar[FieldSpec]
    KIND: ClassVar[str] = "parameter"

    def __post_init__(self) -> None:
        validate_fields(self, self.SPEC)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The parameter names, in declaration order."""
        return tuple(cls.SPEC)

    @classmethod
    def describe(cls, name: str) -> tuple[str, str]:
        """``(unit, description)`` of one parameter, for help texts and documents."""
        unit, desc, _low, _inc = cls.SPEC[name]
        return unit, desc

    @classmethod
    def unknown(cls, name: str) -> str:
        """The error text for a name this set does not have."""
        return f"unknown {cls.KIND} {name!r} (known: {', '.join(cls.SPEC)})"

    def with_values(self, values: Mapping[str, float] | None = None, /, **more: float) -> Self:
        """A copy with some values replaced; an unknown name is a :class:`UsageError`."""
        merged = {**(values or {}), **more}
        for name in merged:
            if name not in self.SPEC:
                raise UsageError(self.unknown(name))
        return dataclasses.replace(self, **merged)  # type: ignore[type-var]

    def with_overrides(self, overrides: Mapping[str, float] | Iterable[str]) -> Self:
        """A copy with :class:`Overrides` applied (or ``NAME=VALUE`` strings, parsed once)."""
        if not isinstance(overrides, Mapping):
            overrides = Overrides.parse_assignments(overrides)
        return self.with_values(overrides)

    def with_toml(self, path: str | Path) -> Self:
        """A copy with the values of a TOML file of top-level ``NAME = number`` lines."""
        return self.with_values(read_toml_values(path, self.SPEC, self.unknown))

    @classmethod
    def from_sources(
        cls,
        toml_path: str | Path | None = None,
        overrides: Mapping[str, float] | Iterable[str] = (),
    ) -> Self:
        """The defaults, then the TOML file (if any), then the overrides."""
        params = cls()
        if toml_path is not None:
            params = params.with_toml(toml_path)
        return params.with_overrides(overrides)

    def as_dict(self) -> dict[str, float]:
        """The values by name, in declaration order."""
        return {name: getattr(self, name) for name in self.SPEC}


MAX_PARAMS_BYTES = 1 << 20
"""The largest parameter file read."""


def read_toml_values(path: str | Path, names: Iterable[str], unknown: Any) -> Overrides:
    """The ``NAME = number`` lines of a TOML parameter file, each name one of ``names``.

    ``unknown(name)`` words the error for a name not in ``names``; every error is one
    :class:`UsageError` naming the file (a binary file included).
    """
    path = Path(path)
    known = set(names)
    if path.exists() and not path.is_file():  # a directory, or a device that never ends
        raise UsageError(f"cannot read parameter file {path}: not a regular file")
    try:
        with path.open("rb") as fh:
            raw = fh.read(MAX_PARAMS_BYTES + 1)  # a device such as /dev/full has no end
        if len(raw) > MAX_PARAMS_BYTES:
            raise UsageError(f"parameter file {path} is larger than {MAX_PARAMS_BYTES >> 20} MiB")
        data = tomllib.loads(raw.decode("utf-8"))
    except OSError as exc:
        raise UsageError(f"cannot read parameter file {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise UsageError(f"parameter file {path} is not a text file (UTF-8 TOML)") from None
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"parameter file {path} is not valid TOML: {exc}") from None
    values: dict[str, float] = {}
    for name, value in data.items():
        if name not in known:
            raise UsageError(f"parameter file {path}: {unknown(name)}")
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise UsageError(f"parameter file {path}: {name} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise UsageError(f"parameter file {path}: {name} must be finite, got {value}")
        values[name] = float(value)
    return Overrides(values)


_SPEC: FieldSpec = {
    "m_kg": ("kg", "mass of the case without the eccentric", 0.0, False),
    "m1_kg": ("kg", "mass of the eccentric (point mass of the pendulum)", 0.0, False),
    "a_m": ("m", "eccentricity: reduced length of the pendulum", 0.0, False),
    "mu": ("-", "Coulomb friction coefficient between feet and plane", 0.0, True),
    "g_m_s2": ("m/s^2", "acceleration of gravity", 0.0, False),
    "M0_n_m": ("N*m", "motor stall torque at full duty, eq. (4)", 0.0, True),
    "k_n_m_s": ("N*m*s/rad", "motor torque loss per unit speed, eq. (4)", 0.0, True),
}


@dataclass(frozen=True, slots=True)
class Params(ParamSet):
    """The constants of eqs. (1)-(7); defaults are the paper's Table 3.

    Table 3 gives k as 0.020 "N*m*s"; since it multiplies an angular speed in rad/s, it is read
    here as N*m*s/rad.
    """

    SPEC: ClassVar[FieldSpec] = _SPEC

    m_kg: float = 1.325
    m1_kg: float = 0.5
    a_m: float = 0.06
    mu: float = 0.3
    g_m_s2: float = 9.8
    M0_n_m: float = 0.341
    k_n_m_s: float = 0.020
