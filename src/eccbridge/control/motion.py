"""What the planar controllers know of the rig's motion: a table of motion primitives.

The body moves in slides, one or two per revolution of a wheel, and keeps sliding for a while
after its motor is cut; how far depends on where in its revolution the wheel was cut. So the
planar controllers (:mod:`eccbridge.control.planar`) plan with four **primitives**, one wheel each
at a fixed duty, and for each the table says:

* ``per_rev``: the body's motion per revolution of the wheel in steady running, in the body
  frame at the start of the revolution (``dx`` along the case, ``dy`` across it, ``dtheta``);
  for the turns, where the body turns about (:meth:`PrimitiveModel.turn_centre`);
* ``coast``: the motion still to come after a cut, by the angle the wheel has turned since the
  primitive started from rest (bins of ``2*pi/bins_per_rev`` over the first revolutions, then
  periodic): what :meth:`PrimitiveModel.coast_at` interpolates;
* ``steps``: the motion over each bin while the wheel runs on (what happens between a reading of
  the pose and the moment a cut reaches the motor);
* ``unsafe``: the bins where a cut leaves the model's domain (a foot lifts: the transversal wheel
  at full duty cut near 120 degrees); a controller does not cut there.

This module is only the interface and its arithmetic: the table is built from the planar model by
:mod:`eccbridge.studies.motion_table` (the host's control code never imports the simulator) and
handed to the controllers by the command line, or read from a TOML file measured on a real rig.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from eccbridge.errors import UsageError

TAU = 2.0 * math.pi
PRIMITIVES = ("forward", "back", "left", "right")
"""``forward``/``back``: the longitudinal wheel moves the case along its axis; ``left``/``right``:
the transversal wheel turns it counter-clockwise / clockwise (heading up / down)."""


@dataclass(frozen=True, slots=True)
class Motion:
    """A rigid motion in the body frame at its start: along the case, across it, turn."""

    dx_m: float = 0.0
    dy_m: float = 0.0
    dtheta_rad: float = 0.0

    def then(self, other: Motion) -> Motion:
        """This motion followed by ``other`` (given in the body frame where this one ends)."""
        c, s = math.cos(self.dtheta_rad), math.sin(self.dtheta_rad)
        return Motion(
            self.dx_m + c * other.dx_m - s * other.dy_m,
            self.dy_m + s * other.dx_m + c * other.dy_m,
            self.dtheta_rad + other.dtheta_rad,
        )

    def scaled(self, f: float) -> Motion:
        """A fraction of this motion (for a fraction of a bin)."""
        return Motion(f * self.dx_m, f * self.dy_m, f * self.dtheta_rad)

    def mix(self, other: Motion, f: float) -> Motion:
        """``(1 - f) * self + f * other``, component by component (interpolation)."""
        g = 1.0 - f
        return Motion(
            g * self.dx_m + f * other.dx_m,
            g * self.dy_m + f * other.dy_m,
            g * self.dtheta_rad + f * other.dtheta_rad,
        )


def apply_motion(x_m: float, y_m: float, theta_rad: float, m: Motion) -> tuple[float, float, float]:
    """The world pose after ``m``, done from the world pose ``(x, y, theta)``."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    return x_m + c * m.dx_m - s * m.dy_m, y_m + s * m.dx_m + c * m.dy_m, theta_rad + m.dtheta_rad


@dataclass(frozen=True, slots=True)
class PrimitiveModel:
    """One primitive: a wheel at a fixed duty, and what the body does under it (module notes)."""

    name: str
    duty0: float
    duty1: float
    per_rev: Motion
    coast: tuple[Motion, ...]
    steps: tuple[Motion, ...]
    unsafe: tuple[bool, ...]
    bins_per_rev: int

    def __post_init__(self) -> None:
        if self.name not in PRIMITIVES:
            raise UsageError(f"motion table: unknown primitive {self.name!r}")
        if (self.duty0 == 0.0) == (self.duty1 == 0.0):
            raise UsageError(f"motion table: primitive {self.name} must drive exactly one wheel")
        n = self.bins_per_rev
        if n < 4 or len(self.coast) < 2 * n or len(self.coast) % n:
            raise UsageError(
                f"motion table: primitive {self.name} needs whole revolutions of coast bins "
                f"(at least 2 of {n} bins)"
            )
        if len(self.unsafe) != len(self.coast) or len(self.steps) != len(self.coast):
            raise UsageError(
                f"motion table: primitive {self.name}: one step and one unsafe flag per coast bin"
            )
        if all(self.unsafe[-n:]):  # a controller could never cut it: it would run on for ever
            raise UsageError(
                f"motion table: primitive {self.name} has no wheel angle where a cut is safe "
                "(every coast left the model: rebuild the table)"
            )

    @property
    def wheel(self) -> int:
        """The wheel this primitive drives (0 longitudinal, 1 transversal)."""
        return 0 if self.duty0 != 0.0 else 1

    def _bin(self, turned_rad: float) -> float:
        """The fractional bin index of a wheel angle turned since the start (periodic after
        the table's first revolution: the last tabulated revolution repeats)."""
        n = self.bins_per_rev
        k = max(0.0, turned_rad) / TAU * n
        last = len(self.coast) - n  # first bin of the last tabulated revolution
        if k >= len(self.coast) - 1:
            k = last + math.fmod(k - last, n)
        return k

    def coast_at(self, turned_rad: float) -> Motion:
        """The motion still to come if the motor is cut when the wheel has turned this far."""
        k = self._bin(turned_rad)
        i = int(k)
        j = i + 1 if i + 1 < len(self.coast) else len(self.coast) - self.bins_per_rev
        return self.coast[i].mix(self.coast[j], k - i)

    def ahead(self, from_rad: float, to_rad: float) -> Motion:
        """The motion while the wheel runs on from one angle (turned since the start) to another."""
        out = Motion()
        a = max(0.0, from_rad)
        step = TAU / self.bins_per_rev
        while a < to_rad - 1e-12:
            k = self._bin(a)
            i = int(k)
            end = min(to_rad, a + (i + 1 - k) * step)
            out = out.then(self.steps[i].scaled((end - a) / step))
            a = end
        return out

    def stop_after(self, turned_rad: float, lead_rad: float) -> Motion:
        """Where the body comes to rest if the cut lands ``lead_rad`` of wheel angle from now."""
        return self.ahead(turned_rad, turned_rad + lead_rad).then(
            self.coast_at(turned_rad + lead_rad)
        )

    def safe_at(self, turned_rad: float) -> bool:
        """Whether a cut at this angle keeps the body in the model's domain (both neighbours)."""
        k = self._bin(turned_rad)
        i = int(k)
        j = i + 1 if i + 1 < len(self.unsafe) else len(self.unsafe) - self.bins_per_rev
        return not (self.unsafe[i] or self.unsafe[j])

    def turn_centre(self) -> tuple[float, float]:
        """The body-frame point the body turns about in steady running (a turn primitive).

        The rotation by ``dtheta`` about body point c moves the origin by ``(I - R) c``; solved
        for c. For a primitive that does not turn, a point far away on the lateral axis.
        """
        m = self.per_rev
        c, s = math.cos(m.dtheta_rad), math.sin(m.dtheta_rad)
        a, b = 1.0 - c, s  # I - R = [[a, b], [-b, a]]
        det = a * a + b * b
        if det < 1e-12:
            return 0.0, math.copysign(1e6, m.dtheta_rad or 1.0)
        return (a * m.dx_m - b * m.dy_m) / det, (b * m.dx_m + a * m.dy_m) / det


@dataclass(frozen=True, slots=True)
class MotionTable:
    """The four primitives and where the table came from (module notes)."""

    primitives: Mapping[str, PrimitiveModel]
    source: str = ""

    def __post_init__(self) -> None:
        missing = [n for n in PRIMITIVES if n not in self.primitives]
        if missing:
            raise UsageError(f"motion table: missing primitive(s) {', '.join(missing)}")
        checks = (
            ("forward", self.primitives["forward"].per_rev.dx_m > 0, "move the case forward"),
            ("back", self.primitives["back"].per_rev.dx_m < 0, "move the case back"),
            ("left", self.primitives["left"].per_rev.dtheta_rad > 0, "turn counter-clockwise"),
            ("right", self.primitives["right"].per_rev.dtheta_rad < 0, "turn clockwise"),
        )
        for name, ok, what in checks:
            if not ok:
                raise UsageError(f"motion table: primitive {name} does not {what}")

    def __getitem__(self, name: str) -> PrimitiveModel:
        return self.primitives[name]

    def to_toml(self) -> str:
        """The table as TOML (read back by :func:`load_motion_table`)."""
        out = [f"source = {_toml_str(self.source)}", ""]
        for name in PRIMITIVES:
            pm = self.primitives[name]
            out += [
                f"[{name}]",
                f"duty0 = {pm.duty0!r}",
                f"duty1 = {pm.duty1!r}",
                f"bins_per_rev = {pm.bins_per_rev}",
                f"per_rev = {_triple(pm.per_rev)}",
                "coast = [" + ", ".join(_triple(m) for m in pm.coast) + "]",
                "steps = [" + ", ".join(_triple(m) for m in pm.steps) + "]",
                "unsafe = [" + ", ".join(str(u).lower() for u in pm.unsafe) + "]",
                "",
            ]
        return "\n".join(out)


def _toml_str(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _triple(m: Motion) -> str:
    return f"[{m.dx_m!r}, {m.dy_m!r}, {m.dtheta_rad!r}]"


def _motion(value: Any, where: str) -> Motion:
    if not (isinstance(value, list) and len(value) == 3):
        raise UsageError(f"{where}: expected [dx_m, dy_m, dtheta_rad], got {value!r}")
    nums = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise UsageError(f"{where}: expected finite numbers, got {v!r}")
        nums.append(float(v))
    return Motion(*nums)


def motion_table_from_mapping(data: Mapping[str, Any], where: str) -> MotionTable:
    """A table from parsed TOML; every error names ``where`` and the key."""
    prims: dict[str, PrimitiveModel] = {}
    for name in PRIMITIVES:
        raw = data.get(name)
        if not isinstance(raw, Mapping):
            raise UsageError(f"{where}: no [{name}] table")
        at = f"{where}: [{name}]"
        try:
            coast, steps, unsafe = raw["coast"], raw["steps"], raw["unsafe"]
            if not all(isinstance(v, list) for v in (coast, steps, unsafe)):
                raise UsageError(f"{at}: coast, steps and unsafe must be arrays")
            prims[name] = PrimitiveModel(
                name,
                float(raw["duty0"]),
                float(raw["duty1"]),
                _motion(raw["per_rev"], f"{at} per_rev"),
                tuple(_motion(m, f"{at} coast") for m in coast),
                tuple(_motion(m, f"{at} steps") for m in steps),
                tuple(bool(u) for u in unsafe),
                int(raw["bins_per_rev"]),
            )
        except KeyError as exc:
            raise UsageError(f"{at}: missing key {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise UsageError(f"{at}: {exc}") from None
    return MotionTable(prims, str(data.get("source", "")))


def load_motion_table(path: Path) -> MotionTable:
    """A table from a TOML file written by :meth:`MotionTable.to_toml`."""
    from eccbridge.control.path import read_text_file

    try:
        data = tomllib.loads(read_text_file(path, "motion table"))
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"motion table {path}: not valid TOML: {exc}") from None
    return motion_table_from_mapping(data, f"motion table {path}")
