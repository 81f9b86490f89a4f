"""click types for the numbers the command line takes: finite floats in a range, and NAME=VALUE.

click's ``float`` and ``FloatRange`` accept ``nan`` (every comparison with it is false, so no
bound catches it) and ``inf``; a ``--duration nan`` then ran forever or not at all, and a
``--connect-timeout nan`` hung on a silent port. These types refuse both, with click's one-line
usage error (exit 2). :data:`PARAM` parses ``--param NAME=VALUE`` into ``(name, number)`` at the
command line, so the model receives numbers (:class:`sim_backend.model.params.Overrides`), never
text to parse again.
"""

from __future__ import annotations

import math
from typing import Any

import click


class FiniteFloat(click.ParamType[float, Any]):
    """A finite float, optionally within ``[lo, hi]`` (``lo_open``/``hi_open`` exclude a bound)."""

    name = "number"

    def __init__(
        self,
        lo: float | None = None,
        hi: float | None = None,
        *,
        lo_open: bool = False,
        hi_open: bool = False,
    ) -> None:
        self.lo, self.hi, self.lo_open, self.hi_open = lo, hi, lo_open, hi_open

    def describe(self) -> str:
        """``in (0, 600]`` and the like, for messages and help."""
        if self.lo is None and self.hi is None:
            return "a finite number"
        if self.hi is None:
            return f"{'>' if self.lo_open else '>='} {self.lo:g}"
        if self.lo is None:
            return f"{'<' if self.hi_open else '<='} {self.hi:g}"
        left, right = "(" if self.lo_open else "[", ")" if self.hi_open else "]"
        return f"in {left}{self.lo:g}, {self.hi:g}{right}"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if isinstance(value, float | int) and not isinstance(value, bool):
            number = float(value)
        else:
            try:
                number = float(str(value).strip())
            except ValueError:
                self.fail(f"{value!r} is not a valid float", param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        lo_bad = self.lo is not None and (number < self.lo or (self.lo_open and number == self.lo))
        hi_bad = self.hi is not None and (number > self.hi or (self.hi_open and number == self.hi))
        if lo_bad or hi_bad:
            self.fail(f"must be {self.describe()}, got {value!r}", param, ctx)
        return number


class ParamAssignment(click.ParamType[tuple[str, float], Any]):
    """``NAME=VALUE`` with VALUE a finite number -> ``(NAME, float)``."""

    name = "NAME=VALUE"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if isinstance(value, tuple):
            return value
        name, sep, text = str(value).partition("=")
        name = name.strip()
        if not sep or not name:
            self.fail(f"expected NAME=VALUE, got {value!r}", param, ctx)
        try:
            number = float(text.strip())
        except ValueError:
            self.fail(f"parameter {name}: {text.strip()!r} is not a number", param, ctx)
        if not math.isfinite(number):
            self.fail(f"parameter {name}: {text.strip()!r} is not a finite number", param, ctx)
        return name, number


class Friction(FiniteFloat):
    """A friction coefficient: a finite number, or the name of a surface of the library.

    Names are looked up in :mod:`eccbridge.surfaces` (Table 2's surfaces and those recorded by
    ``eccbridge fit --surface NAME``), so ``--mu glass`` is ``--mu 0.52``.
    """

    name = "mu"

    def __init__(self) -> None:
        super().__init__()  # the range is the model's to check, as for any parameter

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if isinstance(value, float | int) and not isinstance(value, bool):
            return super().convert(value, param, ctx)
        try:
            float(str(value).strip())
        except ValueError:
            from eccbridge.errors import UsageError
            from eccbridge.surfaces import lookup_mu

            try:
                return lookup_mu(str(value))
            except UsageError as exc:
                known = str(exc).partition("(known: ")[2].rstrip(")")
                self.fail(f"{value!r} is not a valid float nor a known surface (known: {known})",
                          param, ctx)  # fmt: skip
        return super().convert(value, param, ctx)


PARAM = ParamAssignment()
FRICTION = Friction()
FINITE = FiniteFloat()
POSITIVE = FiniteFloat(0.0, lo_open=True)
NON_NEGATIVE = FiniteFloat(0.0)


def overrides_of(params: tuple[tuple[str, float], ...], mu: float | None) -> Any:
    """``--param`` (in order) then ``--mu`` as one :class:`~sim_backend.model.params.Overrides`.

    Imports the simulator, so call it inside a simulating command."""
    from sim_backend.model.params import Overrides

    return Overrides.of([*params, *([("mu", mu)] if mu is not None else [])])
