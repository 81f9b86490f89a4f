"""The simulated camera's optics and clock: where it hangs, what it sees, when it exposes.

A pinhole camera above the floor, looking down (optionally tilted and rolled), with radial lens
distortion ``k1``, ``k2`` (OpenCV's model) applied to the ideal picture at the end, and a clock of
its own: frame ``k`` is exposed around camera time ``k / fps``, and camera time runs ``offset_s +
(1 + drift_ppm * 1e-6) * t_dev`` against the device's time ``t_dev``. Plain numpy; the world
frame is the simulated rig's (x along the case at the start, y to its left, z up, metres).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from eccbridge.errors import UsageError

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class CameraSpec:
    """Everything that sets the simulated camera: sensor, placement, lens, exposure, clock.

    ``view_m`` is the width of floor seen across the image when the camera looks straight down
    (it sets the focal length: ``width_px * height_m / view_m`` pixels). ``noise`` is the sigma
    of the sensor's Gaussian pixel noise in grey levels, ``exposure_s`` the shutter time (motion
    blur, and how an LED switching during it shows half lit), ``drop_rate`` the probability that
    a frame never arrives, ``latency_s`` how long after its exposure ends a frame is delivered.
    """

    width_px: int = 640
    height_px: int = 480
    fps: float = 60.0
    height_m: float = 1.0
    view_m: float = 0.5
    centre_x_m: float = 0.0
    centre_y_m: float = 0.0
    tilt_deg: float = 0.0
    tilt_azimuth_deg: float = 0.0
    roll_deg: float = 0.0
    k1: float = 0.0
    k2: float = 0.0
    exposure_s: float = 0.004
    noise: float = 2.0
    drop_rate: float = 0.0
    latency_s: float = 0.0
    offset_s: float = 0.0
    drift_ppm: float = 0.0
    seed: int = 0
    jpeg_quality: int = 90

    def __post_init__(self) -> None:
        checks = [
            ("width_px", 16 <= self.width_px <= 8192),
            ("height_px", 16 <= self.height_px <= 8192),
            ("fps", 0.0 < self.fps <= 1000.0),
            ("height_m", self.height_m > 0.2),
            ("view_m", self.view_m > 0.0),
            ("tilt_deg", 0.0 <= self.tilt_deg < 45.0),
            ("exposure_s", 0.0 < self.exposure_s <= 1.0 / self.fps),
            ("noise", 0.0 <= self.noise <= 50.0),
            ("drop_rate", 0.0 <= self.drop_rate < 1.0),
            ("latency_s", 0.0 <= self.latency_s <= 1.0),
            ("drift_ppm", abs(self.drift_ppm) <= 10_000.0),
            ("jpeg_quality", 1 <= self.jpeg_quality <= 100),
        ]
        for name, ok in checks:
            if not ok:
                raise UsageError(
                    f"simulated camera: {name} = {getattr(self, name)} is out of range"
                )
        for name in (
            "centre_x_m",
            "centre_y_m",
            "tilt_azimuth_deg",
            "roll_deg",
            "k1",
            "k2",
            "offset_s",
        ):
            if not math.isfinite(getattr(self, name)):
                raise UsageError(f"simulated camera: {name} must be a finite number")

    # ------------------------------------------------------------------ geometry

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` in pixels."""
        return self.width_px, self.height_px

    @property
    def focal_px(self) -> float:
        """The focal length in pixels."""
        return self.width_px * self.height_m / self.view_m

    @property
    def camera_matrix(self) -> FloatArray:
        """The intrinsic matrix K (principal point at the image centre)."""
        f = self.focal_px
        return np.array(
            [[f, 0.0, self.width_px / 2.0], [0.0, f, self.height_px / 2.0], [0.0, 0.0, 1.0]]
        )

    @property
    def distortion(self) -> FloatArray:
        """OpenCV's distortion coefficients ``(k1, k2, p1, p2, k3)``."""
        return np.array([self.k1, self.k2, 0.0, 0.0, 0.0])

    def rotation(self) -> FloatArray:
        """World-to-camera rotation (camera x right, y down, z along the optical axis)."""
        down = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # columns: axes
        r = math.radians(self.roll_deg)
        roll = np.array(
            [[math.cos(r), -math.sin(r), 0.0], [math.sin(r), math.cos(r), 0.0], [0.0, 0.0, 1.0]]
        )
        az, t = math.radians(self.tilt_azimuth_deg), math.radians(self.tilt_deg)
        tilt = axis_rotation(np.array([math.sin(az), -math.cos(az), 0.0]), t)
        cam_to_world = tilt @ down @ roll
        out: FloatArray = cam_to_world.T
        return out

    def translation(self) -> FloatArray:
        """World-to-camera translation (the lens at ``(centre_x, centre_y, height)``)."""
        centre = np.array([self.centre_x_m, self.centre_y_m, self.height_m])
        out: FloatArray = -self.rotation() @ centre
        return out

    def plane_homography(self, z_m: float) -> FloatArray:
        """The homography from ``(x, y, 1)`` on the horizontal plane at height ``z_m`` to ideal
        (undistorted) pixels: ``K [r1 r2 (z r3 + t)]``."""
        rot, t = self.rotation(), self.translation()
        m = np.column_stack((rot[:, 0], rot[:, 1], z_m * rot[:, 2] + t))
        out: FloatArray = self.camera_matrix @ m
        return out

    def project(self, points_m: FloatArray) -> FloatArray:
        """Ideal pixels of ``(n, 3)`` world points."""
        cam = points_m @ self.rotation().T + self.translation()
        uv = cam @ self.camera_matrix.T
        out: FloatArray = uv[:, :2] / uv[:, 2:3]
        return out

    def floor_point(self, u_px: float, v_px: float, z_m: float = 0.0) -> tuple[float, float]:
        """The point of the plane at height ``z_m`` seen at ideal pixel ``(u, v)``."""
        h_inv = np.linalg.inv(self.plane_homography(z_m))
        p = h_inv @ np.array([u_px, v_px, 1.0])
        return float(p[0] / p[2]), float(p[1] / p[2])

    @property
    def distorted(self) -> bool:
        """Whether the lens distorts (the ideal picture must be remapped)."""
        return self.k1 != 0.0 or self.k2 != 0.0

    def distort_pixels(self, ideal_px: FloatArray) -> FloatArray:
        """Where ideal pixels ``(n, 2)`` land on the distorted sensor."""
        k = self.camera_matrix
        x = (ideal_px[:, 0] - k[0, 2]) / k[0, 0]
        y = (ideal_px[:, 1] - k[1, 2]) / k[1, 1]
        r2 = x * x + y * y
        g = 1.0 + self.k1 * r2 + self.k2 * r2 * r2
        return np.column_stack((x * g * k[0, 0] + k[0, 2], y * g * k[1, 1] + k[1, 2]))

    def undistort_pixels(self, sensor_px: FloatArray, iterations: int = 8) -> FloatArray:
        """The ideal pixels that land on sensor pixels ``(n, 2)`` (fixed-point inversion)."""
        k = self.camera_matrix
        xd = (sensor_px[:, 0] - k[0, 2]) / k[0, 0]
        yd = (sensor_px[:, 1] - k[1, 2]) / k[1, 1]
        x, y = xd.copy(), yd.copy()
        for _ in range(iterations):
            r2 = x * x + y * y
            g = 1.0 + self.k1 * r2 + self.k2 * r2 * r2
            x, y = xd / g, yd / g
        return np.column_stack((x * k[0, 0] + k[0, 2], y * k[1, 1] + k[1, 2]))

    # ------------------------------------------------------------------ time

    @property
    def rate(self) -> float:
        """How fast camera time runs against device time (1 + drift)."""
        return 1.0 + self.drift_ppm * 1e-6

    def camera_time(self, t_dev_s: float) -> float:
        """Camera time at device time ``t_dev_s``."""
        return self.offset_s + self.rate * t_dev_s

    def device_time(self, t_cam_s: float) -> float:
        """Device time at camera time ``t_cam_s``."""
        return (t_cam_s - self.offset_s) / self.rate

    def exposure(self, index: int) -> tuple[float, float]:
        """Device times at which frame ``index``'s exposure opens and closes."""
        mid = index / self.fps
        half = self.exposure_s / 2.0
        return self.device_time(mid - half), self.device_time(mid + half)


def axis_rotation(axis: FloatArray, angle_rad: float) -> FloatArray:
    """Rodrigues' rotation by ``angle_rad`` about the unit vector ``axis``."""
    x, y, z = axis / np.linalg.norm(axis)
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    cross = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    out: FloatArray = c * np.eye(3) + s * cross + (1.0 - c) * np.outer([x, y, z], [x, y, z])
    return out
