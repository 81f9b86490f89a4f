"""The device's settings record (docs/protocol.md 3.2) on the host: names, values, checks, files.

The record is :class:`eccbridge.protocol.SetSettings` (what ``SET_SETTINGS`` sends and
``SETTINGS`` returns); this module gives its fields as a rig owner reads and writes them
(``eccbridge config``, :meth:`eccbridge.rig.Rig.update_settings`): polarities as booleans, the name
as text, every value checked against the spec's ranges before it reaches the device, and a TOML
file to export and import.
"""

from __future__ import annotations

import math
import struct
import tomllib
from collections.abc import Mapping
from typing import Any

from eccbridge import protocol as p
from eccbridge.errors import UsageError
from eccbridge.protocol.limits import COUNTS_PER_REV_MIN, WATCHDOG_MAX_MS, WATCHDOG_MIN_MS

NAMES: tuple[str, ...] = p.SetSettings._fields
"""Every setting, in the record's order."""
FLAGS = ("enc0_reverse", "enc1_reverse", "motor0_reverse", "motor1_reverse")
GAINS = ("kp0", "ki0", "kd0", "kff0", "kp1", "ki1", "kd1", "kff1")
RANGES: dict[str, tuple[int, int]] = {
    "counts_per_rev": (COUNTS_PER_REV_MIN, 0xFFFF),
    "watchdog_ms": (WATCHDOG_MIN_MS, WATCHDOG_MAX_MS),
    "telemetry_hz": (0, 0xFFFF),  # the device also refuses more than its control rate
}
HELP: dict[str, str] = {
    "counts_per_rev": "encoder counts per wheel revolution (both wheels)",
    "enc0_reverse": "wheel 0's encoder counts the other way",
    "enc1_reverse": "wheel 1's encoder counts the other way",
    "motor0_reverse": "motor 0 is driven the other way",
    "motor1_reverse": "motor 1 is driven the other way",
    "watchdog_ms": "host watchdog at boot, ms",
    "telemetry_hz": "telemetry rate at boot, Hz (0 = off)",
    "kp0": "wheel 0 speed loop: duty per rad/s of error",
    "ki0": "wheel 0 speed loop: duty per rad of integrated error",
    "kd0": "wheel 0 speed loop: duty per rad/s^2",
    "kff0": "wheel 0 speed loop: feed-forward duty per rad/s",
    "kp1": "wheel 1 speed loop: duty per rad/s of error",
    "ki1": "wheel 1 speed loop: duty per rad of integrated error",
    "kd1": "wheel 1 speed loop: duty per rad/s^2",
    "kff1": "wheel 1 speed loop: feed-forward duty per rad/s",
    "name": f"the rig's name, up to {p.NAME_BYTES} printable ASCII characters",
}
Value = int | float | bool | str


def _check_name(name: str) -> bytes:
    data = name.encode("ascii", errors="replace")
    if len(data) > p.NAME_BYTES or any(not 0x20 <= c <= 0x7E for c in data):
        raise UsageError(
            f"setting name: up to {p.NAME_BYTES} printable ASCII characters, not {name!r}"
        )
    return data


def parse(name: str, value: Value) -> int | float | bytes:
    """A setting's wire value from text (``"1920"``, ``"true"``, ``"0.2"``) or a typed value."""
    if name not in NAMES:
        raise UsageError(f"unknown setting {name!r}; the settings are: {', '.join(NAMES)}")
    if name == "name":
        return _check_name(str(value))
    text = str(value).strip().lower()
    try:
        if name in FLAGS:
            if text in ("1", "true", "yes", "on"):
                return 1
            if text in ("0", "false", "no", "off"):
                return 0
            raise ValueError
        if name in GAINS:
            gain = float(text)
            if not (math.isfinite(gain) and gain >= 0.0):
                raise ValueError
            return gain
        number = int(text, 0)
    except ValueError:
        if name in FLAGS:
            kind = "0/1 or true/false"
        else:
            kind = "a finite number >= 0" if name in GAINS else "a whole number"
        raise UsageError(f"setting {name}: {kind}, not {value!r}") from None
    lo, hi = RANGES[name]
    if not lo <= number <= hi:
        raise UsageError(f"setting {name} must be {lo}..{hi}, not {number}")
    return number


def with_changes(record: p.SetSettings, changes: Mapping[str, Value]) -> p.SetSettings:
    """``record`` with the named settings changed, each checked."""
    merged: list[Any] = list(record)
    for name, value in changes.items():
        merged[NAMES.index(name)] = parse(name, value)  # parse refuses an unknown name first
    return p.SetSettings(*merged)


def _f32(x: float) -> float:
    value: float = struct.unpack("<f", struct.pack("<f", x))[0]
    return value


def shortest(value: float) -> float:
    """The shortest decimal that is the same binary32 value (0.15, not 0.15000000596046448)."""
    for digits in range(1, 10):
        short = float(f"{value:.{digits}g}")
        if _f32(short) == value:
            return short
    return value


def as_dict(record: p.SetSettings) -> dict[str, Value]:
    """The settings as a person reads them: flags as booleans, the name as text, the gains as
    the shortest decimals of their binary32 values."""
    out: dict[str, Value] = {}
    for name in NAMES:
        value = getattr(record, name)
        if name in FLAGS:
            out[name] = bool(value)
        elif name == "name":
            out[name] = bytes(value).rstrip(b"\0").decode("ascii", errors="replace")
        elif name in GAINS:
            out[name] = shortest(value)
        else:
            out[name] = value
    return out


def check(record: p.SetSettings) -> None:
    """Raise :class:`UsageError` naming the first setting of ``record`` out of its range."""
    for name, value in as_dict(record).items():
        parse(name, value)


def format_value(value: Value) -> str:
    """One value of :func:`as_dict` as ``get`` prints it (and TOML reads it back)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


def to_toml(record: p.SetSettings, comment: str) -> str:
    """An export file: one ``name = value`` line per setting under a comment."""
    lines = [f"# {line}" for line in comment.splitlines()]
    for name, value in as_dict(record).items():
        if isinstance(value, str):
            text = '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
        else:
            text = format_value(value)
        lines.append(f"{name} = {text}  # {HELP[name]}")
    return "\n".join(lines) + "\n"


def from_toml(text: str, source: str) -> dict[str, Value]:
    """The settings of an export file (any subset of the names), unchecked."""
    try:
        data: dict[str, Any] = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"{source}: not a settings file: {exc}") from None
    out: dict[str, Value] = {}
    for name, value in data.items():
        if name not in NAMES:
            raise UsageError(f"{source}: unknown setting {name!r}")
        if not isinstance(value, int | float | bool | str):
            raise UsageError(f"{source}: setting {name} has no single value: {value!r}")
        out[name] = value
    return out
