"""Paths in the plane for ``eccbridge follow``: waypoints, progress along them, cross-track error.

A path is a polyline through waypoints (metres, world frame), read from CSV (``x_m,y_m`` columns,
optionally ``heading_deg`` on the last row) or TOML (``[[waypoint]]`` tables with ``x_m``,
``y_m``, and optionally ``heading_deg`` on the last one). The follower tracks its progress ``s``
(metres along the path) by projecting the body onto the path near where it was, so a path that
crosses or closes on itself (a square back to its start) is followed in order.
"""

from __future__ import annotations

import csv
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

from eccbridge.errors import UsageError

MIN_SEGMENT_M = 1e-4


@dataclass(frozen=True, slots=True)
class Path:
    """A polyline through ``points``; ``final_heading_rad`` (or None) is the heading to end in."""

    points: tuple[tuple[float, float], ...]
    final_heading_rad: float | None = None
    name: str = "path"
    _cum: tuple[float, ...] = field(default=(), repr=False, compare=False)

    def __post_init__(self) -> None:
        if len(self.points) < 2:
            raise UsageError(f"{self.name}: a path needs at least two waypoints")
        for x, y in self.points:
            if not (math.isfinite(x) and math.isfinite(y)):
                raise UsageError(f"{self.name}: waypoints must be finite numbers")
        cum = [0.0]
        for (ax, ay), (bx, by) in zip(self.points, self.points[1:], strict=False):
            seg = math.hypot(bx - ax, by - ay)
            if seg < MIN_SEGMENT_M:
                raise UsageError(f"{self.name}: two consecutive waypoints coincide at ({ax}, {ay})")
            cum.append(cum[-1] + seg)
        object.__setattr__(self, "_cum", tuple(cum))

    @property
    def length_m(self) -> float:
        """Total length."""
        return self._cum[-1]

    def point_at(self, s_m: float) -> tuple[float, float]:
        """The point ``s_m`` metres along the path (clamped to its ends)."""
        s = min(max(s_m, 0.0), self.length_m)
        for i in range(len(self.points) - 1):
            if s <= self._cum[i + 1] or i == len(self.points) - 2:
                (ax, ay), (bx, by) = self.points[i], self.points[i + 1]
                f = (s - self._cum[i]) / (self._cum[i + 1] - self._cum[i])
                return ax + f * (bx - ax), ay + f * (by - ay)
        raise AssertionError("unreachable")  # pragma: no cover

    def _projections(self, x: float, y: float) -> list[tuple[float, float]]:
        """``(distance, s)`` of the nearest point of each segment."""
        out = []
        for i in range(len(self.points) - 1):
            (ax, ay), (bx, by) = self.points[i], self.points[i + 1]
            dx, dy = bx - ax, by - ay
            seg2 = dx * dx + dy * dy
            f = min(1.0, max(0.0, ((x - ax) * dx + (y - ay) * dy) / seg2))
            px, py = ax + f * dx, ay + f * dy
            out.append((math.hypot(x - px, y - py), self._cum[i] + f * math.sqrt(seg2)))
        return out

    def distance(self, x: float, y: float) -> float:
        """Distance from ``(x, y)`` to the nearest point of the path (the cross-track error)."""
        return min(d for d, _ in self._projections(x, y))

    def progress(self, x: float, y: float, s_prev: float, window_m: float) -> float:
        """Progress of ``(x, y)``: the nearest point within ``window_m`` ahead of ``s_prev`` (or a
        little behind it), never less than ``s_prev``."""
        best: tuple[float, float] | None = None
        proj = self._projections(x, y)
        for i in range(len(self.points) - 1):
            lo, hi = self._cum[i], self._cum[i + 1]
            if hi < s_prev - window_m / 4 or lo > s_prev + window_m:
                continue
            s = proj[i][1]
            s = min(max(s, s_prev - window_m / 4), s_prev + window_m)
            px, py = self.point_at(s)
            d = math.hypot(x - px, y - py)
            if best is None or d < best[0]:
                best = (d, s)
        return s_prev if best is None else max(s_prev, best[1])


def path_from_points(
    points: Sequence[tuple[float, float]], heading_deg: float | None, name: str
) -> Path:
    """A :class:`Path`, the heading given in degrees."""
    heading = None if heading_deg is None else math.radians(heading_deg)
    if heading is not None and not math.isfinite(heading):
        raise UsageError(f"{name}: the final heading must be a finite number")
    return Path(tuple(points), heading, name)


def _num(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise UsageError(f"{where}: expected a number, got {value!r}")
    try:
        return float(value)
    except ValueError:
        raise UsageError(f"{where}: expected a number, got {value!r}") from None


MAX_FILE_BYTES = 16 << 20
"""The largest input file read (a path, a motion table): a device such as /dev/zero has no end."""


def read_text_file(path: FsPath, what: str) -> str:
    """The text of the small input file ``path`` (``what``: the kind, for messages), or one
    :class:`UsageError` saying why not: unreadable, larger than :data:`MAX_FILE_BYTES`, not
    UTF-8 text."""
    try:
        with path.open("rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise UsageError(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    if len(data) > MAX_FILE_BYTES:
        raise UsageError(f"{what} {path} is larger than {MAX_FILE_BYTES >> 20} MiB")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise UsageError(f"{what} {path} is not a text file (UTF-8)") from None


def load_path(path: FsPath) -> Path:
    """A path from a CSV or TOML file of waypoints (module notes)."""
    name = str(path)
    text = read_text_file(path, "path")
    points: list[tuple[float, float]] = []
    heading: float | None = None
    if path.suffix.lower() == ".toml":
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise UsageError(f"{name}: not valid TOML: {exc}") from None
        rows = data.get("waypoint")
        if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
            raise UsageError(f"{name}: expected [[waypoint]] tables with x_m and y_m")
        for i, row in enumerate(rows):
            where = f"{name}: waypoint {i + 1}"
            unknown = sorted(set(row) - {"x_m", "y_m", "heading_deg"})
            if unknown:
                raise UsageError(f"{where}: unknown key {unknown[0]!r}")
            if "x_m" not in row or "y_m" not in row:
                raise UsageError(f"{where}: needs x_m and y_m")
            points.append((_num(row["x_m"], where), _num(row["y_m"], where)))
            if "heading_deg" in row:
                if i != len(rows) - 1:
                    raise UsageError(f"{where}: only the last waypoint may have a heading")
                heading = _num(row["heading_deg"], where)
    else:
        reader = csv.DictReader(line for line in text.splitlines() if not line.startswith("#"))
        fields = reader.fieldnames or []
        if "x_m" not in fields or "y_m" not in fields:
            raise UsageError(f"{name}: a CSV path needs x_m and y_m columns (header line)")
        rows_csv = list(reader)
        for i, r in enumerate(rows_csv):
            where = f"{name}: line {i + 2}"
            points.append((_num(r["x_m"], where), _num(r["y_m"], where)))
            value = (r.get("heading_deg") or "").strip()
            if value:
                if i != len(rows_csv) - 1:
                    raise UsageError(f"{where}: only the last waypoint may have a heading")
                heading = _num(value, where)
    return path_from_points(points, heading, name)
