"""Pure geometry of the 2D drawing of the rig: case, feet, both eccentrics, the body's trail.

Kept free of Rerun so that the shapes can be tested on their own and reused by any renderer.
Everything is in metres in the plane's frame, x along the case's long axis at the start, y to its
left, **y up** (a renderer whose screen y points down flips it). The drawing is a top view of the
case and its four feet (Table 1: feet 13.1 cm apart longitudinally, 11.3 cm transversally). The
eccentrics turn in vertical planes, which a top view cannot show, so each is drawn as a *dial*
folded into the picture: a circle of radius ``a`` (2.5 cm) around its axle with a rod to the point
mass at the wheel's true angle, ``phi = 0`` hanging down (towards -y of the body), increasing
counter-clockwise, as the model's side view of wheel 0 (docs/model.md). The dials turn with the
case. The trail is decimated in space (a point per ``spacing_m`` of travel), and thinned when it
grows long, so that one frame of the drawing stays small however long the run is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

FEET_LONGITUDINAL_M = 0.131
"""Distance between the front and rear feet (Table 1)."""
FEET_TRANSVERSAL_M = 0.113
"""Distance between the left and right feet (Table 1)."""
CASE_MARGIN_M = 0.01
"""How far the drawn case outline reaches beyond the feet (the paper gives no case size)."""
ECCENTRIC_RADIUS_M = 0.025
"""The eccentricity ``a`` of both wheels (Table 1)."""
ECCENTRIC_CENTRES_M = ((-0.035, 0.0), (0.035, 0.0))
"""Where the two dials sit in the case frame: wheel 0 (longitudinal) behind, wheel 1 in front."""
CIRCLE_POINTS = 33


@dataclass(frozen=True, slots=True)
class Pose2D:
    """The case's pose on the plane: its centre and its heading (rad, counter-clockwise)."""

    x_m: float = 0.0
    y_m: float = 0.0
    theta_rad: float = 0.0

    def apply(self, points: FloatArray) -> FloatArray:
        """Map ``(n, 2)`` points from the case frame to the plane."""
        c, s = math.cos(self.theta_rad), math.sin(self.theta_rad)
        rot = np.array([[c, -s], [s, c]])
        out: FloatArray = points @ rot.T + np.array([self.x_m, self.y_m])
        return out


def _half_sizes() -> tuple[float, float]:
    return FEET_LONGITUDINAL_M / 2.0, FEET_TRANSVERSAL_M / 2.0


def feet_local() -> FloatArray:
    """The four feet in the case frame: rear right, front right, front left, rear left."""
    hx, hy = _half_sizes()
    return np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])


def case_outline_local() -> FloatArray:
    """The case outline in the case frame, closed (5 points), ``CASE_MARGIN_M`` beyond the feet."""
    hx, hy = _half_sizes()
    hx += CASE_MARGIN_M
    hy += CASE_MARGIN_M
    return np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy], [-hx, -hy]])


def _circle(centre: tuple[float, float], radius: float) -> FloatArray:
    a = np.linspace(0.0, 2.0 * math.pi, CIRCLE_POINTS)
    return np.column_stack((centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a)))


def eccentric_rod_local(wheel: int, phi_rad: float) -> FloatArray:
    """Axle and point mass of ``wheel``'s dial at angle ``phi_rad``, in the case frame."""
    cx, cy = ECCENTRIC_CENTRES_M[wheel]
    a = ECCENTRIC_RADIUS_M
    return np.array([[cx, cy], [cx + a * math.sin(phi_rad), cy - a * math.cos(phi_rad)]])


@dataclass(frozen=True, slots=True)
class Frame:
    """One picture: every shape already in the plane's frame (metres, y up)."""

    case: FloatArray
    """Closed outline, (5, 2)."""
    feet: FloatArray
    """(4, 2)."""
    dials: list[FloatArray]
    """One circle per drawn eccentric, (CIRCLE_POINTS, 2) each."""
    rods: list[FloatArray]
    """One (2, 2) rod per drawn eccentric, axle first."""
    masses: FloatArray
    """The point masses, (n_wheels, 2)."""


def _local_shapes() -> tuple[FloatArray, list[slice]]:
    """The fixed shapes in the case frame, stacked into one array (one transform a frame)."""
    parts = [case_outline_local(), feet_local()]
    parts += [_circle(c, ECCENTRIC_RADIUS_M) for c in ECCENTRIC_CENTRES_M]
    slices, start = [], 0
    for part in parts:
        slices.append(slice(start, start + len(part)))
        start += len(part)
    return np.concatenate(parts), slices


_LOCAL, _SLICES = _local_shapes()


def draw(pose: Pose2D, phis: tuple[float | None, float | None]) -> Frame:
    """The drawing of the case at ``pose`` with the eccentrics at ``phis`` (None: not drawn).

    ``phis`` are the true angles (ground truth ``phi0``/``phi1`` in simulation, else from the
    encoder counts); a wheel the source does not know (the line model has only wheel 0) is None.
    The fixed shapes and the rods are moved to the plane in one matrix product, because the
    logger draws 30 frames a second and small numpy calls dominate the cost.
    """
    known = [(w, phi) for w, phi in enumerate(phis) if phi is not None and math.isfinite(phi)]
    wheels = [w for w, _ in known]
    rods = [eccentric_rod_local(w, phi) for w, phi in known]
    world = pose.apply(np.concatenate([_LOCAL, *rods]) if rods else _LOCAL)
    base = len(_LOCAL)
    world_rods = [world[base + 2 * k : base + 2 * k + 2] for k in range(len(rods))]
    return Frame(
        case=world[_SLICES[0]],
        feet=world[_SLICES[1]],
        dials=[world[_SLICES[2 + w]] for w in wheels],
        rods=world_rods,
        masses=np.array([r[1] for r in world_rods]).reshape(-1, 2),
    )


@dataclass
class Trail:
    """The body's path, one point per ``spacing_m`` of travel, at most ``max_points`` points.

    When full, every other point is dropped and the spacing doubled, so the trail keeps its whole
    extent at a coarser resolution. ``changed`` tells a renderer whether the last :meth:`add`
    altered it (an unchanged trail need not be sent again).
    """

    spacing_m: float = 0.001
    max_points: int = 1000
    points: list[tuple[float, float]] = field(default_factory=list)
    changed: bool = False

    def add(self, x_m: float, y_m: float) -> bool:
        """Offer the body's current position; returns (and sets ``changed``) if it was kept."""
        self.changed = False
        if not (math.isfinite(x_m) and math.isfinite(y_m)):
            return False
        if self.points:
            lx, ly = self.points[-1]
            if math.hypot(x_m - lx, y_m - ly) < self.spacing_m:
                return False
        self.points.append((x_m, y_m))
        if len(self.points) > self.max_points:
            last = self.points[-1]
            self.points = self.points[::2]
            if self.points[-1] != last:
                self.points.append(last)
            self.spacing_m *= 2.0
        self.changed = True
        return True

    def array(self) -> FloatArray:
        """The trail as an ``(n, 2)`` array."""
        return np.array(self.points, dtype=np.float64).reshape(-1, 2)


def frame_times(t_s: FloatArray, last_s: float, fps: float) -> list[int]:
    """Indices into the sorted times ``t_s`` at which to draw a frame, about ``fps`` a second.

    A frame is drawn at the first sample at least ``1/fps`` after the previous frame
    (``last_s``, -inf before the first), so the rate holds across batches of any size.
    """
    period = 1.0 / fps
    out: list[int] = []
    for i, t in enumerate(t_s.tolist()):
        if t - last_s >= period:
            out.append(i)
            last_s = t
    return out


def wheel_angle_from_counts(counts: FloatArray, counts_per_rev: int) -> FloatArray:
    """Wheel angles (rad) from encoder counts (angle 0 at the count 0 of ``reset_encoders``)."""
    return counts.astype(np.float64) * (2.0 * math.pi / counts_per_rev)
