"""What the simulated camera films: the rig's case as it is built, its markers, the sync LED.

The case (Table 1: feet 13.1 cm apart along it and 11.3 cm across, its top 1 cm beyond them) is
seen from above. Its top carries four ArUco markers (``DICT_4X4_50`` ids 0-3, 30 mm, one in each
corner, each with a white quiet zone) at the height ``top_m``. The eccentrics turn in vertical
planes, which a camera above cannot see; on the rig a small mirror at 45 degrees beside each disc
shows its face to the camera, so each disc appears folded flat into the top view (as in the
recordings' drawing): a white dial of 25 mm radius with its own marker (ids 10 and 11, 20 mm,
printed mirrored so that the reflection reads right) turning with the wheel's angle, ``phi = 0``
with the marker upright and the eccentric's dot hanging towards -y of the case. The sync LED lies
on the floor, fixed, near a corner of the picture. These are the places ``eccbridge track
markers`` prints and the tracker's default layout expects (a test holds the two together).
"""

from __future__ import annotations

from dataclasses import dataclass, field

FOOT_DX_M = 0.131
FOOT_DY_M = 0.113
CASE_MARGIN_M = 0.01


@dataclass(frozen=True, slots=True)
class Marker:
    """One printed ArUco marker: its id, centre and angle in the case frame, side in metres.

    ``side_m`` is the black square's side; the white quiet zone around it is one bit cell wide.
    """

    id: int
    x_m: float
    y_m: float
    side_m: float
    angle_rad: float = 0.0


def _corner_markers() -> tuple[Marker, ...]:
    x, y, side = 0.048, 0.045, 0.030
    return (
        Marker(0, x, y, side),
        Marker(1, -x, y, side),
        Marker(2, -x, -y, side),
        Marker(3, x, -y, side),
    )


@dataclass(frozen=True, slots=True)
class Dial:
    """An eccentric's disc as the camera sees it in its mirror: centre (case frame), radius, the
    marker's id and side, and where the eccentric's mass dot sits from the centre."""

    wheel: int
    marker_id: int
    x_m: float
    y_m: float
    radius_m: float = 0.025
    marker_side_m: float = 0.020
    mass_radius_m: float = 0.021


@dataclass(frozen=True, slots=True)
class Scene:
    """The rig's looks: case size and height, markers, dials, LED and floor."""

    dictionary: str = "DICT_4X4_50"
    half_length_m: float = FOOT_DX_M / 2.0 + CASE_MARGIN_M
    half_width_m: float = FOOT_DY_M / 2.0 + CASE_MARGIN_M
    top_m: float = 0.09
    feet_m: tuple[tuple[float, float], ...] = (
        (-FOOT_DX_M / 2, -FOOT_DY_M / 2),
        (FOOT_DX_M / 2, -FOOT_DY_M / 2),
        (FOOT_DX_M / 2, FOOT_DY_M / 2),
        (-FOOT_DX_M / 2, FOOT_DY_M / 2),
    )
    markers: tuple[Marker, ...] = field(default_factory=_corner_markers)
    dials: tuple[Dial, ...] = (Dial(0, 10, -0.035, 0.0), Dial(1, 11, 0.035, 0.0))
    led_image_fraction: tuple[float, float] = (0.93, 0.08)
    """Where the LED appears, as fractions of the image's width and height (it lies on the
    floor at the point seen there)."""
    led_radius_m: float = 0.004
    case_grey: int = 55
    floor_grey: int = 120
    floor_contrast: float = 28.0
    led_off_grey: int = 70
    led_on_grey: int = 235
