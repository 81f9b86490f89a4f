"""The surface library: friction coefficients by name, each with where it came from.

Seeded with the paper's Table 2 (the five surfaces the rig was tried on) and extended by
``eccbridge fit --surface NAME``, which records the fitted mu with its interval and the run it
came from. Wherever a command takes ``--mu`` it can take a name instead of a number
(:func:`lookup_mu`), so that a simulation runs "on glass" or "on our bench".

The user's entries live in one TOML file, ``$ECCBRIDGE_SURFACES`` or
``$XDG_CONFIG_HOME/eccbridge/surfaces.toml`` (``~/.config/...`` by default)::

    [surfaces.bench-top]
    mu = 0.412
    low = 0.410
    high = 0.414
    source = "eccbridge fit of runs/bench.csv, 2026-12-17"

An entry of the file overrides a built-in one of the same name. Names are compared in lower
case with runs of spaces, underscores and dashes read as one dash ("Laminated chipboard 1" is
``laminated-chipboard-1``). This module is light (standard library only) so that option
parsing can use it.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from eccbridge.errors import UsageError


@dataclass(frozen=True, slots=True)
class Surface:
    """One surface: its friction coefficient, optional 95 % interval, and its source."""

    name: str
    mu: float
    source: str
    low: float | None = None
    high: float | None = None


TABLE2 = (
    Surface("laminated-chipboard-1", 0.31, "paper, Table 2, No 1: smooth, uniform embossing"),
    Surface("glass", 0.52, "paper, Table 2, No 2: smooth"),
    Surface("laminated-chipboard-2", 0.35, "paper, Table 2, No 3: smooth, moth-eye pattern"),
    Surface("plywood", 0.34, "paper, Table 2, No 4: very rough, non-uniform"),
    Surface("plastic", 0.32, "paper, Table 2, No 5: slightly rough, uniform"),
)
"""The paper's surfaces (Table 2), always in the library."""


def normalise(name: str) -> str:
    """The library's spelling of a surface name."""
    return re.sub(r"[\s_\-]+", "-", name.strip().lower()).strip("-")


def library_path() -> Path:
    """Where the user's surfaces are kept (the file need not exist)."""
    env = os.environ.get("ECCBRIDGE_SURFACES")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "eccbridge" / "surfaces.toml"


def _number(path: Path, name: str, key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise UsageError(f"surface library {path}: {name}.{key} must be a number, got {value!r}")
    return float(value)


def load_library(path: Path | None = None) -> dict[str, Surface]:
    """Built-in surfaces, then those of the library file (which override)."""
    lib = {s.name: s for s in TABLE2}
    path = library_path() if path is None else path
    if not path.exists():
        return lib
    if not path.is_file():  # a directory, or a device that never ends
        raise UsageError(f"cannot read surface library {path}: not a regular file")
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except OSError as exc:
        raise UsageError(f"cannot read surface library {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"surface library {path} is not valid TOML: {exc}") from None
    table = data.get("surfaces", {})
    if not isinstance(table, dict):
        raise UsageError(f"surface library {path}: [surfaces] must be a table")
    for raw, entry in table.items():
        name = normalise(raw)
        if not isinstance(entry, dict) or "mu" not in entry:
            raise UsageError(f"surface library {path}: {raw} needs a mu")
        mu = _number(path, raw, "mu", entry["mu"])
        if mu < 0.0:
            raise UsageError(f"surface library {path}: {raw}.mu must be >= 0, got {mu:g}")
        low = _number(path, raw, "low", entry["low"]) if "low" in entry else None
        high = _number(path, raw, "high", entry["high"]) if "high" in entry else None
        lib[name] = Surface(name, mu, str(entry.get("source", "")), low, high)
    return lib


def lookup_mu(text: str, path: Path | None = None) -> float:
    """A friction coefficient given as a number or as a surface name of the library."""
    try:
        value = float(text)
    except ValueError:
        pass
    else:
        if not (math.isfinite(value) and value >= 0.0):
            raise UsageError(f"mu must be a finite number >= 0, got {text}")
        return value
    lib = load_library(path)
    name = normalise(text)
    if name not in lib:
        raise UsageError(
            f"mu: {text!r} is neither a number nor a known surface "
            f"(known: {', '.join(sorted(lib))}; add one with eccbridge fit --surface NAME)"
        )
    return lib[name].mu


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", " ") + '"'


def add_surface(surface: Surface, path: Path | None = None) -> Path:
    """Write ``surface`` into the library file (replacing an entry of that name)."""
    path = library_path() if path is None else path
    entries: dict[str, Surface] = {}
    if path.exists():
        builtin = {s.name for s in TABLE2}
        entries = {
            k: v for k, v in load_library(path).items() if k not in builtin or _in_file(path, k)
        }
    name = normalise(surface.name)
    if not name:
        raise UsageError("a surface needs a name")
    entries[name] = Surface(name, surface.mu, surface.source, surface.low, surface.high)
    lines = [
        "# eccbridge surface library: friction coefficients by name (eccbridge fit --surface).",
        "# Built-in surfaces (the paper's Table 2) need no entry; an entry here overrides one.",
    ]
    for s in sorted(entries.values(), key=lambda s: s.name):
        lines += ["", f"[surfaces.{s.name}]", f"mu = {s.mu!r}"]
        if s.low is not None and s.high is not None:
            lines += [f"low = {s.low!r}", f"high = {s.high!r}"]
        lines.append(f"source = {_quote(s.source)}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    except OSError as exc:
        raise UsageError(f"cannot write surface library {path}: {exc.strerror}") from None
    return path


def _in_file(path: Path, name: str) -> bool:
    with path.open("rb") as fh:
        table = tomllib.load(fh).get("surfaces", {})
    return any(normalise(k) == name for k in table)
