"""Wheel-speed profiles: the model, TOML and inline parsing, validation, device tables, running.

A :class:`Profile` gives each wheel a sequence of :class:`Segment` s. Every segment drives its
wheel either open loop (``drive = "duty"``, duty in [-1, 1], the paper's eq. (4) motor law at
full duty) or closed loop (``drive = "speed"``, rad/s), and is one of these kinds:

========== ================================================ ==================================
kind       value                                            parameters
========== ================================================ ==================================
constant   ``value``                                        value
ramp       linear from ``start`` to ``end``                 start, end
trapezoid  0 -> ``peak`` in ``rise_s``, held ``hold_s``,    peak, rise_s, hold_s, fall_s
           back to 0 in ``fall_s``
sine       ``mean + amplitude * sin(2 pi t / period_s)``    mean, amplitude, period_s
square     ``mean +- amplitude``, back and forth            mean, amplitude, period_s
phase      ``mean + amplitude * cos(phi - phase_deg)``:     mean, amplitude, phase_deg, points
           phase-locked to the wheel's angle phi
pulse      ``peak`` while phi is within ``width_deg`` after  base, peak, start_deg, width_deg
           ``start_deg``, else ``base``: locked to phi
========== ================================================ ==================================

Why phase-locked modulation is first-class: in the paper's model the case moves because the
wheel's speed varies within each revolution; a wheel held at an exactly constant speed (for
mu = 0.3, any speed up to about 19 rad/s) leaves the case standing, friction holding it all the
way round. Open-loop duty (the wheel speeds up and slows down with gravity) and speed modulated
with the wheel's angle are what move the rig.

Each segment lasts ``duration_s`` seconds or ``revolutions`` turns of its wheel (trapezoids
derive their duration). Each segment becomes one device table (spec §4.1) that the device runs
by itself; a **sequence** is run by the host: when a wheel's segment ends (``PROFILE_DONE``, or the
revolutions counted from its encoder), the host uploads and starts that wheel's next segment. The
previous one is uploaded with ``HOLD`` so the wheel keeps its last value during the upload (a
few milliseconds). Segments that end after a number of revolutions are stopped by the host,
with a device duration as a safety cap.

Inline syntax (command line), one wheel per ``;``-separated item, segments joined by ``+``::

    w0=duty:1.0@11rev                   constant duty 1.0 for 11 revolutions
    w0=speed:13.1@5s                    constant 13.1 rad/s for 5 s
    w0=speed.ramp:0:13@2s+speed:13@5s   ramp 0 -> 13 rad/s in 2 s, then 13 rad/s for 5 s
    w0=speed.trapezoid:13:1:3:1         peak 13, rise 1 s, hold 3 s, fall 1 s
    w0=duty.sine:0.6:0.3:0.5@10s        mean 0.6, amplitude 0.3, period 0.5 s, for 10 s
    w0=duty.square:0:0.8:2@10s          +-0.8 every second (period 2 s), for 10 s
    w0=speed.phase:13.1:3@11rev         13.1 + 3 cos(phi) rad/s, 11 revolutions
    w0=speed.phase:13.1:3:90@11rev      ... with the modulation shifted by 90 degrees
    w0=duty.pulse:-0.6:-1:200:120@11rev duty -1 from phi 200 to 320 degrees, else -0.6
"""

from __future__ import annotations

import contextlib
import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from eccbridge import protocol as p
from eccbridge import resources
from eccbridge.errors import EccbridgeError, UsageError

MAX_SPEED_RAD_S = 40.0
"""The motors' speed limit (firmware ``MAX_SPEED_RAD_S``); higher setpoints are refused."""
KINDS = ("constant", "ramp", "trapezoid", "sine", "square", "phase", "pulse")
DRIVES = ("duty", "speed")
_PARAMS: dict[str, tuple[str, ...]] = {
    "constant": ("value",),
    "ramp": ("start", "end"),
    "trapezoid": ("peak", "rise_s", "hold_s", "fall_s"),
    "sine": ("mean", "amplitude", "period_s"),
    "square": ("mean", "amplitude", "period_s"),
    "phase": ("mean", "amplitude", "phase_deg", "points"),
    "pulse": ("base", "peak", "start_deg", "width_deg"),
}
_DEFAULTS: dict[str, float] = {"phase_deg": 0.0, "points": 24.0, "mean": 0.0, "start": 0.0}
_COMMON = ("kind", "drive", "duration_s", "revolutions")
TABLE_POINTS_DEFAULT = 24
SQUARE_EDGE = 0.01
"""Fraction of a square wave's period spent on each edge (the table interpolates linearly)."""
PULSE_EDGE_DEG = 3.0
"""Wheel angle spent on each edge of a pulse (the table interpolates linearly)."""
REV_CAP_FACTOR = 3.0
"""Device-side cap of a revolution-counted segment, in multiples of its expected duration."""
MAX_DURATION_S = 1e6
"""Longest segment (about 11.6 days; also bounds rise/hold/fall and a revolution count's cap):
longer is a typing mistake, and 1e300 cannot even be encoded as the wire's f32."""
MAX_REVOLUTIONS = 1e6
MIN_PERIOD_S = 0.02
"""Shortest sine or square period: 20 control ticks at 1 kHz, so the table is still a wave."""
NOMINAL_SPEED_AT_FULL_DUTY = 12.8
"""rad/s a wheel turns on average at |duty| 1 (the model's mean, 122 rpm): only used to size the
safety cap of duty segments counted in revolutions."""


@dataclass(frozen=True, slots=True)
class Segment:
    """One piece of a wheel's profile (see the module docstring for kinds and parameters)."""

    kind: str
    drive: str
    params: Mapping[str, float]
    duration_s: float | None = None
    revolutions: float | None = None

    def __post_init__(self) -> None:
        where = f"{self.drive}.{self.kind} segment"
        if self.kind not in KINDS:
            raise UsageError(f"unknown segment kind {self.kind!r} (known: {', '.join(KINDS)})")
        if self.drive not in DRIVES:
            raise UsageError(f"{where}: drive must be duty or speed, got {self.drive!r}")
        for name, value in self.params.items():
            if not math.isfinite(value):
                raise UsageError(f"{where}: {name} must be a finite number, got {value}")
        if self.kind == "trapezoid":
            if self.duration_s is not None or self.revolutions is not None:
                raise UsageError(f"{where}: its duration is rise_s + hold_s + fall_s")
            for name in ("rise_s", "hold_s", "fall_s"):
                if not 0 <= self.params[name] <= MAX_DURATION_S:
                    raise UsageError(
                        f"{where}: {name} must be in [0, {MAX_DURATION_S:g}] s, "
                        f"got {self.params[name]:g}"
                    )
            if self.length_s is None or self.length_s <= 0:
                raise UsageError(f"{where}: rise_s + hold_s + fall_s must be > 0")
        elif (self.duration_s is None) == (self.revolutions is None):
            raise UsageError(f"{where}: give exactly one of duration_s and revolutions")
        if self.duration_s is not None and not 0 < self.duration_s <= MAX_DURATION_S:
            raise UsageError(
                f"{where}: duration must be in (0, {MAX_DURATION_S:g}] s, got {self.duration_s:g}"
            )
        if self.revolutions is not None and not 0 < self.revolutions <= MAX_REVOLUTIONS:
            raise UsageError(
                f"{where}: revolutions must be in (0, {MAX_REVOLUTIONS:g}], "
                f"got {self.revolutions:g}"
            )
        if self.kind in ("sine", "square"):
            period = self.params["period_s"]
            if not MIN_PERIOD_S <= period <= MAX_DURATION_S:
                raise UsageError(
                    f"{where}: period_s must be in [{MIN_PERIOD_S:g}, {MAX_DURATION_S:g}] s "
                    f"(the device's control tick is 1 ms), got {period:g}"
                )
        if self.kind == "pulse":
            width = self.params["width_deg"]
            if not 4 * PULSE_EDGE_DEG <= width <= 360 - 4 * PULSE_EDGE_DEG:
                raise UsageError(
                    f"{where}: width_deg must be in [{4 * PULSE_EDGE_DEG:g}, "
                    f"{360 - 4 * PULSE_EDGE_DEG:g}], got {width:g}"
                )
        if self.kind == "phase":
            n = self.params["points"]
            if n != int(n) or not 2 <= n <= 255:
                raise UsageError(f"{where}: points must be an integer in 2..255, got {n:g}")
        limit = 1.0 if self.drive == "duty" else MAX_SPEED_RAD_S
        unit = "" if self.drive == "duty" else " rad/s"
        lo, hi = self.value_range()
        if max(abs(lo), abs(hi)) > limit + 1e-9:
            what = "duty" if self.drive == "duty" else "speed"
            raise UsageError(
                f"{where}: {what} reaches {max(abs(lo), abs(hi)):g}{unit}, over the motor's "
                f"limit of {limit:g}{unit}"
            )

    @property
    def length_s(self) -> float | None:
        """Duration in seconds when known before running (not for revolution counts)."""
        if self.kind == "trapezoid":
            return self.params["rise_s"] + self.params["hold_s"] + self.params["fall_s"]
        return self.duration_s

    def value_range(self) -> tuple[float, float]:
        """Lowest and highest value the segment commands."""
        q = self.params
        if self.kind == "constant":
            return q["value"], q["value"]
        if self.kind == "ramp":
            return min(q["start"], q["end"]), max(q["start"], q["end"])
        if self.kind == "trapezoid":
            return min(0.0, q["peak"]), max(0.0, q["peak"])
        if self.kind == "pulse":
            return min(q["base"], q["peak"]), max(q["base"], q["peak"])
        amp = abs(q["amplitude"])
        return q["mean"] - amp, q["mean"] + amp

    def mean_value(self) -> float:
        """The average commanded value (sizes the safety cap of revolution counts)."""
        q = self.params
        if self.kind == "constant":
            return q["value"]
        if self.kind == "ramp":
            return (q["start"] + q["end"]) / 2
        if self.kind == "trapezoid":
            return q["peak"]
        if self.kind == "pulse":
            return q["base"] + (q["peak"] - q["base"]) * q["width_deg"] / 360.0
        return q["mean"]

    def expected_s(self) -> float:
        """Expected duration in seconds (revolutions at the mean speed for counted segments)."""
        known = self.length_s
        if known is not None:
            return known
        assert self.revolutions is not None
        mean = abs(self.mean_value())
        speed = mean * NOMINAL_SPEED_AT_FULL_DUTY if self.drive == "duty" else mean
        if speed < 0.5:
            raise UsageError(
                f"{self.drive}.{self.kind} segment counted in revolutions needs a mean "
                f"{'duty' if self.drive == 'duty' else 'speed'} that turns the wheel"
            )
        return self.revolutions * 2 * math.pi / speed

    def inline(self) -> str:
        """The inline spelling of this segment."""
        q = self.params
        names = _PARAMS[self.kind]
        args = ":".join(f"{q[n]:g}" for n in names if n in q)
        head = self.drive if self.kind == "constant" else f"{self.drive}.{self.kind}"
        if self.kind == "trapezoid":
            return f"{head}:{args}"
        dur = (
            f"{self.revolutions:g}rev" if self.revolutions is not None else f"{self.duration_s:g}s"
        )
        return f"{head}:{args}@{dur}"


@dataclass(frozen=True, slots=True)
class Table:
    """One device profile table (spec §4.1) ready to upload."""

    kind: p.ProfileKind
    points: tuple[tuple[float, float], ...]
    options: p.ProfileOption
    duration_s: float

    def messages(self, wheel: int) -> list[p.Message]:
        """PROFILE_BEGIN and the PROFILE_DATA chunks of this table for ``wheel``."""
        msgs: list[p.Message] = [
            p.ProfileBegin(wheel, self.kind, len(self.points), int(self.options), self.duration_s)
        ]
        for first in range(0, len(self.points), p.PROFILE_DATA_POINTS):
            chunk = list(self.points[first : first + p.PROFILE_DATA_POINTS])
            msgs.append(p.profile_data(wheel, first, chunk))
        return msgs


def compile_segment(seg: Segment, max_points: int, *, hold: bool) -> Table:
    """The device table of one segment; ``max_points`` comes from HELLO_REPLY."""
    duty = seg.drive == "duty"
    q = seg.params
    hold_opt = p.ProfileOption.HOLD if hold else p.ProfileOption(0)
    cap = seg.duration_s if seg.duration_s is not None else seg.expected_s() * REV_CAP_FACTOR
    time_kind = p.ProfileKind.DUTY_TIME if duty else p.ProfileKind.SPEED_TIME
    pts: list[tuple[float, float]]
    if seg.kind == "phase":
        n = min(int(q["points"]), max_points)
        shift = math.radians(q["phase_deg"])
        pts = [
            (
                2 * math.pi * k / n,
                q["mean"] + q["amplitude"] * math.cos(2 * math.pi * k / n - shift),
            )
            for k in range(n)
        ]
        kind = p.ProfileKind.DUTY_ANGLE if duty else p.ProfileKind.SPEED_ANGLE
        return Table(kind, tuple(pts), hold_opt, cap)
    if seg.kind == "pulse":
        kind = p.ProfileKind.DUTY_ANGLE if duty else p.ProfileKind.SPEED_ANGLE
        return Table(kind, pulse_points(q), hold_opt, cap)
    if seg.kind == "constant":
        if seg.revolutions is not None:  # a constant on the angle: runs until the cap or the count
            kind = p.ProfileKind.DUTY_ANGLE if duty else p.ProfileKind.SPEED_ANGLE
            return Table(kind, ((0.0, q["value"]),), hold_opt, cap)
        return Table(time_kind, ((0.0, q["value"]), (cap, q["value"])), hold_opt, 0.0)
    if seg.kind == "ramp":
        length = cap if seg.duration_s is not None else seg.expected_s()
        return Table(time_kind, ((0.0, q["start"]), (length, q["end"])), hold_opt, cap)
    if seg.kind == "trapezoid":
        r, h, f = q["rise_s"], q["hold_s"], q["fall_s"]
        xs = [0.0, r, r + h, r + h + f]
        ys = [0.0, q["peak"], q["peak"], 0.0]
        pts = _strictly_increasing(list(zip(xs, ys, strict=True)))
        return Table(time_kind, tuple(pts), hold_opt, 0.0)
    period = q["period_s"]
    repeat = p.ProfileOption.REPEAT | hold_opt
    if seg.kind == "sine":
        n = max(3, min(max_points, TABLE_POINTS_DEFAULT))
        pts = [
            (period * k / (n - 1), q["mean"] + q["amplitude"] * math.sin(2 * math.pi * k / (n - 1)))
            for k in range(n)
        ]
        return Table(time_kind, tuple(pts), repeat, cap)
    # square: +amplitude for the first half period, -amplitude for the second, steep edges
    e = SQUARE_EDGE * period
    hi, lo = q["mean"] + q["amplitude"], q["mean"] - q["amplitude"]
    pts = [(0.0, hi), (period / 2 - e, hi), (period / 2, lo), (period - e, lo), (period, hi)]
    return Table(time_kind, tuple(pts), repeat, cap)


def pulse_points(q: Mapping[str, float]) -> tuple[tuple[float, float], ...]:
    """The angle table of a pulse: four corners, wrapped into [0, 2 pi) and sorted."""
    start, width, edge = q["start_deg"], q["width_deg"], PULSE_EDGE_DEG
    corners = [
        (start, q["base"]),
        (start + edge, q["peak"]),
        (start + width - edge, q["peak"]),
        (start + width, q["base"]),
    ]
    return tuple(sorted((math.radians(a % 360.0), v) for a, v in corners))


def _strictly_increasing(pts: list[tuple[float, float]]) -> list[tuple[float, float]]:
    out: list[tuple[float, float]] = []
    for x, y in pts:
        if out and x <= out[-1][0]:
            out[-1] = (out[-1][0], y)
        else:
            out.append((x, y))
    return out


@dataclass(frozen=True, slots=True)
class Profile:
    """Segments per wheel (0 longitudinal, 1 transversal); a wheel without segments stays still.

    ``hold`` keeps each wheel's last value in force at the end instead of stopping it.
    """

    wheels: Mapping[int, tuple[Segment, ...]]
    name: str = "profile"
    description: str = ""
    hold: bool = False

    def __post_init__(self) -> None:
        if not any(self.wheels.values()):
            raise UsageError(f"profile {self.name!r} is empty: give at least one wheel a segment")
        for wheel in self.wheels:
            if wheel not in (0, 1):
                raise UsageError(f"profile {self.name!r}: no wheel {wheel} (wheels are 0 and 1)")

    def expected_s(self) -> float:
        """How long the profile should take (the longest wheel)."""
        return max(sum(s.expected_s() for s in segs) for segs in self.wheels.values() if segs)

    def inline(self) -> str:
        """The inline spelling of the whole profile."""
        return ";".join(
            f"w{w}=" + "+".join(s.inline() for s in segs)
            for w, segs in sorted(self.wheels.items())
            if segs
        )


# ---------------------------------------------------------------------------------------------
# Parsing


def _number(where: str, name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise UsageError(f"{where}: {name} must be a number, got {value!r}")
    return float(value)


def segment_from_mapping(data: Mapping[str, Any], where: str) -> Segment:
    """A segment from a TOML table; unknown keys are refused."""
    kind = data.get("kind", "constant")
    drive = data.get("drive")
    if not isinstance(kind, str) or kind not in KINDS:
        raise UsageError(f"{where}: unknown kind {kind!r} (known: {', '.join(KINDS)})")
    if drive not in DRIVES:
        raise UsageError(f'{where}: drive must be "duty" or "speed", got {drive!r}')
    allowed = set(_COMMON) | set(_PARAMS[kind])
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise UsageError(
            f"{where}: unknown key {unknown[0]!r} for a {kind} segment "
            f"(allowed: {', '.join(sorted(allowed))})"
        )
    params: dict[str, float] = {}
    for name in _PARAMS[kind]:
        if name in data:
            params[name] = _number(where, name, data[name])
        elif name in _DEFAULTS:
            params[name] = _DEFAULTS[name]
        else:
            raise UsageError(f"{where}: a {kind} segment needs {name}")
    duration = data.get("duration_s")
    revs = data.get("revolutions")
    try:
        return Segment(
            kind,
            str(drive),
            params,
            None if duration is None else _number(where, "duration_s", duration),
            None if revs is None else _number(where, "revolutions", revs),
        )
    except UsageError as exc:
        raise UsageError(f"{where}: {exc}") from None


def profile_from_mapping(data: Mapping[str, Any], name: str) -> Profile:
    """A profile from parsed TOML: ``name``, ``description``, ``hold``, ``[[w0]]``, ``[[w1]]``."""
    allowed = {"name", "description", "hold", "w0", "w1"}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise UsageError(
            f"profile {name}: unknown key {unknown[0]!r} (allowed: {', '.join(sorted(allowed))})"
        )
    wheels: dict[int, tuple[Segment, ...]] = {}
    for wheel in (0, 1):
        raw = data.get(f"w{wheel}", [])
        if isinstance(raw, Mapping):
            raw = [raw]
        if not isinstance(raw, list):
            raise UsageError(f"profile {name}: w{wheel} must be a table or an array of tables")
        segs = []
        for i, item in enumerate(raw):
            if not isinstance(item, Mapping):
                raise UsageError(f"profile {name}: w{wheel} segment {i + 1} is not a table")
            segs.append(segment_from_mapping(item, f"profile {name}: w{wheel} segment {i + 1}"))
        wheels[wheel] = tuple(segs)
    hold = data.get("hold", False)
    if not isinstance(hold, bool):
        raise UsageError(f"profile {name}: hold must be true or false")
    return Profile(
        wheels,
        name=str(data.get("name", name)),
        description=str(data.get("description", "")),
        hold=hold,
    )


MAX_PROFILE_BYTES = 1 << 20
"""The largest profile file read."""


def load_toml(path: Path) -> Profile:
    """A profile from a TOML file, with file and position in every error."""
    try:
        with path.open("rb") as fh:
            raw = fh.read(MAX_PROFILE_BYTES + 1)  # a device such as /dev/full has no end
        if len(raw) > MAX_PROFILE_BYTES:
            raise UsageError(f"profile {path} is larger than {MAX_PROFILE_BYTES >> 20} MiB")
        text = raw.decode("utf-8")
    except OSError as exc:
        raise UsageError(f"cannot read profile {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise UsageError(f"profile {path} is not a text file (UTF-8 TOML)") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"profile {path}: not valid TOML: {exc}") from None
    return profile_from_mapping(data, path.stem)


def _parse_duration(text: str, where: str) -> tuple[float | None, float | None]:
    for suffix, is_rev in (("rev", True), ("ms", False), ("s", False)):
        if text.endswith(suffix):
            try:
                value = float(text[: -len(suffix)])
            except ValueError:
                break
            if suffix == "ms":
                value /= 1000.0
            return (None, value) if is_rev else (value, None)
    raise UsageError(f"{where}: bad duration {text!r} (write e.g. 5s, 250ms or 11rev)")


def parse_segment(text: str, where: str = "inline segment") -> Segment:
    """One inline segment, e.g. ``speed.phase:13.1:3@11rev`` (see the module docstring)."""
    body, at, dur = text.strip().partition("@")
    head, _, args = body.partition(":")
    drive, _, kind = head.partition(".")
    kind = kind or "constant"
    where = f"{where} {text.strip()!r}"
    if drive not in DRIVES:
        raise UsageError(f"{where}: start with duty or speed, e.g. duty:1.0@8s")
    if kind not in KINDS:
        raise UsageError(f"{where}: unknown kind {kind!r} (known: {', '.join(KINDS)})")
    names = _PARAMS[kind]
    values = [a for a in args.split(":")] if args else []
    required = [n for n in names if n not in _DEFAULTS or n in ("mean", "start")]
    if kind == "square":
        required = list(names)
    if not len(required) <= len(values) <= len(names):
        raise UsageError(f"{where}: a {kind} segment takes {':'.join(names)}")
    params: dict[str, float] = {}
    for name, raw in zip(names, values, strict=False):
        try:
            params[name] = float(raw)
        except ValueError:
            raise UsageError(f"{where}: {name} must be a number, got {raw!r}") from None
    for name in names:
        params.setdefault(name, _DEFAULTS.get(name, 0.0))
    duration: float | None = None
    revs: float | None = None
    if at:
        duration, revs = _parse_duration(dur.strip(), where)
    try:
        return Segment(kind, drive, params, duration, revs)
    except UsageError as exc:
        raise UsageError(f"{where}: {exc}") from None


def parse_inline(text: str) -> Profile:
    """A profile from the inline form: ``w0=SEG+SEG;w1=SEG``."""
    wheels: dict[int, tuple[Segment, ...]] = {}
    for item in filter(None, (x.strip() for x in text.replace(" ", ";").split(";"))):
        key, eq, spec = item.partition("=")
        if not eq or key not in ("w0", "w1"):
            raise UsageError(f"inline profile: expected w0=... or w1=..., got {item!r}")
        wheel = int(key[1])
        if wheel in wheels:
            raise UsageError(f"inline profile: {key} given twice")
        wheels[wheel] = tuple(parse_segment(s, key) for s in spec.split("+") if s.strip())
        if not wheels[wheel]:
            raise UsageError(f"inline profile: {key} has no segment")
    return Profile(wheels, name="inline")


def load(spec: str) -> Profile:
    """A profile from a TOML file path, a bundled example's name (``forth``), or an inline spec
    (anything containing ``=``). A file of that name wins over the bundled example."""
    path = Path(spec)
    if path.exists() and "=" not in spec:
        return load_toml(path)
    if "=" in spec:
        return parse_inline(spec)
    bundled = resources.profile_path(spec)
    if bundled is not None:
        return load_toml(bundled)
    if spec.endswith(".toml"):
        return load_toml(path)  # reports the missing file
    known = ", ".join(resources.profile_names()) or "none installed"
    raise UsageError(
        f"profile {spec!r}: no such file, no bundled profile of that name ({known}), "
        "and not an inline profile (w0=...)"
    )


# ---------------------------------------------------------------------------------------------
# Running on a rig


class ProfileAbortedError(EccbridgeError):
    """The device ended a profile early that the host did not end (watchdog, emergency stop,
    another client's command), or the device was replaced under the run (a reconnection): the
    profile cannot go on as planned."""

    exit_code = 3


@dataclass
class _WheelRun:
    segments: tuple[Segment, ...]
    index: int = -1
    start_count: int = 0
    done: bool = False
    device_done: bool = False
    revolutions: float = 0.0
    completed_revs: float = 0.0
    started_at: float = 0.0
    start_seq: int | None = None
    """tel_seq of the latest sample when the segment was started: later ones show it running."""
    start_t_us: int | None = None
    """Device time of that sample: an event from before it belongs to the previous segment."""
    seen_running: bool = False
    host_ended: bool = False
    """The host itself ended or replaced the device's profile (its PROFILE_ABORTED is expected)."""


@dataclass
class ProfileProgress:
    """What a running profile reports: per-wheel segment index and revolutions so far."""

    elapsed_s: float
    fraction: float
    revolutions: dict[int, float] = field(default_factory=dict)


def run_profile(
    rig: Any,
    profile: Profile,
    *,
    duration_s: float | None = None,
    on_progress: Callable[[ProfileProgress], None] | None = None,
    tick_s: float = 0.1,
) -> ProfileProgress:
    """Run ``profile`` on ``rig`` (an open :class:`~eccbridge.rig.Rig` with telemetry on).

    Uploads each wheel's first segment, starts them at the same device tick, and switches
    segments as they end; stops both wheels at the end, or after ``duration_s`` if given.
    ``on_progress`` is called about every ``tick_s`` rig seconds. Returns the final progress.

    A segment has ended on the device when ``EVENT(PROFILE_DONE)`` arrives or, since an event
    can be lost on a noisy line, when telemetry shows the wheel out of profile mode after having
    seen it in. A profile the device aborted on its own, or a device replaced under the run (a
    reconnection: the new session has no profile), raises :class:`ProfileAbortedError`; a
    device that stopped listening or whose model stopped raises the rig's error (``check``).
    """
    info = rig.info
    assert info is not None
    max_points = info.reply.max_profile_points
    cpr = info.reply.counts_per_rev
    done_events: list[tuple[int, int]] = []  # (wheel, t_us)
    aborted: list[tuple[int, int]] = []
    reconnects = rig.stats.reconnects

    def on_event(ev: p.Event) -> None:
        if ev.event == p.EventCode.PROFILE_DONE:
            done_events.append((ev.wheel, ev.t_us))
        elif ev.event == p.EventCode.PROFILE_ABORTED:
            aborted.append((ev.wheel, ev.t_us))

    rig.add_event_listener(on_event)
    runs = {w: _WheelRun(segs) for w, segs in profile.wheels.items() if segs}
    expected = duration_s if duration_s is not None else profile.expected_s()
    t0 = rig.clock()

    def count(wheel: int) -> int:
        latest = rig.latest
        if latest is None:
            return 0
        return int(latest.telemetry.enc0 if wheel == 0 else latest.telemetry.enc1)

    def latest_seq() -> int | None:
        latest = rig.latest
        return None if latest is None else int(latest.seq)

    def upload(wheel: int) -> None:
        run = runs[wheel]
        seg = run.segments[run.index]
        last = run.index == len(run.segments) - 1
        table = compile_segment(seg, max_points, hold=(not last) or profile.hold)
        run.host_ended = run.index > 0  # PROFILE_BEGIN ends what the device still runs
        for msg in table.messages(wheel):
            rig.command(msg)
        run.start_count = count(wheel)
        run.device_done = False
        run.seen_running = False
        run.started_at = rig.clock()

    def start(mask: int) -> None:
        rig.command(p.ProfileStart(mask))
        latest = rig.latest
        for w, run in runs.items():
            if mask & (1 << w):
                run.start_seq = None if latest is None else int(latest.seq)
                run.start_t_us = None if latest is None else int(latest.telemetry.t_us)

    def current(wheel: int, t_us: int) -> _WheelRun | None:
        """The wheel's run if an event at ``t_us`` is about its current segment."""
        run = runs.get(wheel)
        if run is None or run.done:
            return None
        if run.start_t_us is not None and ((t_us - run.start_t_us) & 0xFFFF_FFFF) >= 1 << 31:
            return None  # from before this segment started
        return run

    def out_of_profile(wheel: int) -> bool:
        """Telemetry after the start shows the wheel's profile over (its event may be lost)."""
        run = runs[wheel]
        latest = rig.latest
        if latest is None or run.start_seq is None or latest.seq <= run.start_seq:
            return False
        mode = latest.telemetry.mode0 if wheel == 0 else latest.telemetry.mode1
        if mode == p.WheelMode.PROFILE:
            run.seen_running = True
            return False
        return run.seen_running

    def advance(wheel: int) -> bool:
        """Next segment for ``wheel``; False when it has none left."""
        run = runs[wheel]
        run.index += 1
        if run.index >= len(run.segments):
            run.done = True
            return False
        upload(wheel)
        return True

    def progress() -> ProfileProgress:
        elapsed = rig.clock() - t0
        revs = {}
        for w, run in runs.items():
            cur = 0.0 if run.done else abs(count(w) - run.start_count) / cpr
            revs[w] = run.completed_revs + cur
        return ProfileProgress(elapsed, min(1.0, elapsed / expected) if expected else 1.0, revs)

    def check_device() -> None:
        """Raise when the device no longer runs what the host started."""
        rig.check()
        if rig.stats.reconnects != reconnects:
            raise ProfileAbortedError(
                f"{rig.port_name} was lost and reopened during the profile, after "
                f"{rig.clock() - t0:.2f} s; a profile does not resume on a reopened device, so "
                "the run ends here (the wheels are stopped)"
            )
        while aborted:
            w, t_us = aborted.pop(0)
            run = current(w, t_us)
            if run is None or run.host_ended:
                if run is not None:
                    run.host_ended = False
                continue
            raise ProfileAbortedError(
                f"the device aborted the profile of wheel {w} after {rig.clock() - t0:.2f} s "
                "(an emergency stop, its watchdog, or a command from another client)"
            )

    try:
        mask = 0
        for wheel in runs:
            if advance(wheel):
                mask |= 1 << wheel
        start(mask)

        def segment_over() -> bool:
            if done_events or aborted:
                return True
            for w, run in runs.items():
                if run.done:
                    continue
                revs = run.segments[run.index].revolutions
                if revs is not None and abs(count(w) - run.start_count) >= revs * cpr:
                    return True
                if out_of_profile(w):
                    return True
            return False

        while not all(r.done for r in runs.values()):
            # Wakes at the telemetry frame where a segment's count is reached, not a tick later.
            rig.wait_for(segment_over, tick_s)
            check_device()
            if duration_s is not None and rig.clock() - t0 >= duration_s:
                break
            while done_events:
                w, t_us = done_events.pop(0)
                run = current(w, t_us)
                if run is not None:
                    run.device_done = True
            for w, run in runs.items():
                if run.done:
                    continue
                if out_of_profile(w):
                    run.device_done = True
                    done_events[:] = [e for e in done_events if e[0] != w]  # said the same
                seg = run.segments[run.index]
                turned = abs(count(w) - run.start_count) / cpr
                counted_out = seg.revolutions is not None and turned >= seg.revolutions
                if counted_out or run.device_done:
                    run.completed_revs += turned
                    if advance(w):
                        start(1 << w)
                    elif not profile.hold:
                        run.host_ended = True
                        rig.command(p.SetDuty(1 << w, 0.0, 0.0))
            if on_progress is not None:
                on_progress(progress())
        final = progress()
    finally:
        rig.remove_event_listener(on_event)
        # Best effort: a lost port must not hide the error that ended the run.
        with contextlib.suppress(EccbridgeError):
            if not profile.hold:
                rig.stop()
    if on_progress is not None:
        on_progress(final)
    return final
