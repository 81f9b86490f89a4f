"""Where the markers are on the rig: the tracker's expectation, saved with each calibration.

The default is the layout ``eccbridge track markers`` prints and docs/tracking.md describes:
ArUco ``DICT_4X4_50``; on the case's top, markers 0-3 (30 mm black square, a white quiet zone of
one bit cell around it) centred 48 mm ahead/behind and 45 mm left/right of the feet's centre
(0 front left, 1 rear left, 2 rear right, 3 front right), upright (their top edge towards the
case's left); on each eccentric's disc (seen in a 45-degree mirror, printed mirrored), marker
10 (wheel 0, longitudinal) and 11 (wheel 1, transversal), 20 mm, upright at ``phi = 0`` (the
eccentric hanging down). The case frame is the simulator's: origin at the feet's centre, x
along the case, y to its left.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from eccbridge.vision.errors import CalibrationError

FloatArray = npt.NDArray[np.float64]

DICTIONARIES = (
    "DICT_4X4_50",
    "DICT_4X4_100",
    "DICT_5X5_50",
    "DICT_5X5_100",
    "DICT_6X6_50",
    "DICT_APRILTAG_36h11",
)


@dataclass(frozen=True, slots=True)
class CaseMarker:
    """A marker on the case top: id, centre and angle in the case frame, black square's side."""

    id: int
    x_m: float
    y_m: float
    side_m: float
    angle_rad: float = 0.0

    def corners(self) -> FloatArray:
        """Its four corners in the case frame, in ArUco's order (TL, TR, BR, BL as printed)."""
        s = self.side_m / 2
        c, n = math.cos(self.angle_rad), math.sin(self.angle_rad)
        local = np.array([(-s, s), (s, s), (s, -s), (-s, -s)])
        rot = np.array([[c, -n], [n, c]])
        out: FloatArray = local @ rot.T + (self.x_m, self.y_m)
        return out


@dataclass(frozen=True, slots=True)
class DiscMarker:
    """A marker on an eccentric's disc: id, which wheel, side."""

    id: int
    wheel: int
    side_m: float


def _default_case() -> tuple[CaseMarker, ...]:
    x, y, side = 0.048, 0.045, 0.030
    return (
        CaseMarker(0, x, y, side),
        CaseMarker(1, -x, y, side),
        CaseMarker(2, -x, -y, side),
        CaseMarker(3, x, -y, side),
    )


@dataclass(frozen=True, slots=True)
class MarkerLayout:
    """The dictionary and every marker the tracker looks for."""

    dictionary: str = "DICT_4X4_50"
    case: tuple[CaseMarker, ...] = field(default_factory=_default_case)
    discs: tuple[DiscMarker, ...] = (DiscMarker(10, 0, 0.020), DiscMarker(11, 1, 0.020))

    def __post_init__(self) -> None:
        if self.dictionary not in DICTIONARIES:
            raise CalibrationError(
                f"marker dictionary {self.dictionary!r} is not one of {', '.join(DICTIONARIES)}"
            )
        ids = [m.id for m in self.case] + [d.id for d in self.discs]
        if len(set(ids)) != len(ids):
            raise CalibrationError(f"marker ids must be distinct, got {ids}")
        if not self.case:
            raise CalibrationError("the layout needs at least one marker on the case")
        for m in self.case:
            if not (m.side_m > 0 and math.isfinite(m.x_m) and math.isfinite(m.y_m)):
                raise CalibrationError(f"case marker {m.id}: bad place or size")
        for d in self.discs:
            if d.wheel not in (0, 1) or not d.side_m > 0:
                raise CalibrationError(f"disc marker {d.id}: wheel must be 0 or 1, side > 0")

    @property
    def case_ids(self) -> dict[int, CaseMarker]:
        """The case markers by id."""
        return {m.id: m for m in self.case}

    @property
    def disc_ids(self) -> dict[int, DiscMarker]:
        """The disc markers by id."""
        return {d.id: d for d in self.discs}

    @property
    def smallest_side_m(self) -> float:
        """The smallest marker's side (it sets how small a marker the detector must accept)."""
        return min([m.side_m for m in self.case] + [d.side_m for d in self.discs])

    def case_extent_m(self) -> float:
        """How far the furthest case marker corner lies from the case frame's origin."""
        return float(max(np.hypot(*m.corners().T).max() for m in self.case))

    def as_toml(self) -> str:
        """The ``[layout]`` tables of a calibration file."""
        lines = ["[layout]", f'dictionary = "{self.dictionary}"', ""]
        for m in self.case:
            lines += [
                "[[layout.case]]",
                f"id = {m.id}",
                f"x_m = {m.x_m!r}",
                f"y_m = {m.y_m!r}",
                f"side_m = {m.side_m!r}",
                f"angle_deg = {math.degrees(m.angle_rad)!r}",
                "",
            ]
        for d in self.discs:
            lines += [
                "[[layout.disc]]",
                f"id = {d.id}",
                f"wheel = {d.wheel}",
                f"side_m = {d.side_m!r}",
                "",
            ]
        return "\n".join(lines)

    @classmethod
    def from_toml(cls, table: Mapping[str, Any]) -> MarkerLayout:
        """A layout from the parsed ``[layout]`` table (:class:`CalibrationError` if broken)."""
        try:
            case = tuple(
                CaseMarker(
                    int(m["id"]),
                    float(m["x_m"]),
                    float(m["y_m"]),
                    float(m["side_m"]),
                    math.radians(float(m.get("angle_deg", 0.0))),
                )
                for m in table.get("case", [])
            )
            discs = tuple(
                DiscMarker(int(d["id"]), int(d["wheel"]), float(d["side_m"]))
                for d in table.get("disc", [])
            )
            return cls(str(table.get("dictionary", "DICT_4X4_50")), case, discs)
        except (KeyError, TypeError, ValueError) as exc:
            raise CalibrationError(f"bad [layout] table: {exc}") from None
