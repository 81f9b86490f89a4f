"""The simulated camera: geometry, clock, LED, rendering, and its tie to a simulated device."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")  # the vision extra; ./dev test installs it, so this never skips

from eccbridge.errors import UsageError  # noqa: E402
from eccbridge.rig import Rig  # noqa: E402
from eccbridge.vision.layout import MarkerLayout  # noqa: E402
from sim_backend.camera.led import LedRecorder, LedSchedule  # noqa: E402
from sim_backend.camera.live import CameraTap, LiveCamera, attach  # noqa: E402
from sim_backend.camera.optics import CameraSpec  # noqa: E402
from sim_backend.camera.options import spec_from_assignments, spec_from_query  # noqa: E402
from sim_backend.camera.render import BodyState, Renderer  # noqa: E402
from sim_backend.camera.scene import Scene  # noqa: E402


def test_plane_homography_agrees_with_projection_even_tilted() -> None:
    spec = CameraSpec(tilt_deg=12, tilt_azimuth_deg=40, roll_deg=7, centre_x_m=0.03)
    pts = np.array([(0.1, -0.05, 0.09), (-0.12, 0.08, 0.09), (0.0, 0.0, 0.09)])
    h = spec.plane_homography(0.09)
    p = np.column_stack((pts[:, :2], np.ones(3))) @ h.T
    assert np.allclose(p[:, :2] / p[:, 2:], spec.project(pts), atol=1e-9)


def test_straight_down_camera_sees_x_right_and_y_up() -> None:
    spec = CameraSpec()
    c, right, up = spec.project(np.array([(0, 0, 0), (0.1, 0, 0), (0, 0.1, 0)], dtype=float))
    assert np.allclose(c, (spec.width_px / 2, spec.height_px / 2))
    assert right[0] > c[0] and abs(right[1] - c[1]) < 1e-9
    assert up[1] < c[1] and abs(up[0] - c[0]) < 1e-9
    assert math.isclose(right[0] - c[0], 0.1 * spec.focal_px / spec.height_m)


def test_distortion_round_trips() -> None:
    spec = CameraSpec(k1=-0.2, k2=0.05)
    px = np.array([(10.0, 20.0), (320.0, 240.0), (600.0, 450.0)])
    assert np.allclose(spec.undistort_pixels(spec.distort_pixels(px)), px, atol=1e-4)
    assert not np.allclose(spec.distort_pixels(px)[0], px[0], atol=1.0)  # it does distort


def test_camera_clock_offset_and_drift() -> None:
    spec = CameraSpec(offset_s=3.7, drift_ppm=200, fps=60, exposure_s=0.004)
    assert math.isclose(spec.camera_time(10.0), 3.7 + 10.0 * 1.0002)
    assert math.isclose(spec.device_time(spec.camera_time(2.5)), 2.5)
    t0, t1 = spec.exposure(600)
    assert math.isclose((t1 - t0) * spec.rate, 0.004)
    assert math.isclose(spec.camera_time(0.5 * (t0 + t1)), 10.0)


def test_bad_camera_options_are_usage_errors() -> None:
    with pytest.raises(UsageError, match="unknown simulated camera option 'nois'"):
        spec_from_query("nois=3")
    with pytest.raises(UsageError, match="is not a number"):
        spec_from_assignments(["fps=fast"])
    with pytest.raises(UsageError, match="exposure_s"):
        spec_from_assignments(["exposure_s=0.1"])  # longer than a frame at 60 fps
    spec = spec_from_query("size=320x240&noise=0&drift_ppm=-50")
    assert spec.size == (320, 240) and spec.noise == 0 and spec.drift_ppm == -50


def test_led_on_fraction_integrates_the_pattern() -> None:
    led = LedSchedule((1.0, 2.0, 2.5), initially_on=False)
    assert led.on_fraction(0.0, 0.9) == 0.0
    assert led.on_fraction(1.5, 1.9) == 1.0
    assert math.isclose(led.on_fraction(0.5, 1.5), 0.5)
    assert math.isclose(led.on_fraction(1.9, 2.6), (0.1 + 0.1) / 0.7)
    rec = LedRecorder()
    for k in range(40):
        rec.record(k * 0.1, 10 <= k < 20)
    assert rec.toggles_s == [1.0, 2.0] and not rec.initially_on


def test_scene_and_tracker_layout_agree() -> None:
    """The simulated rig carries its markers where the tracker's default layout expects them."""
    scene, layout = Scene(), MarkerLayout()
    assert scene.dictionary == layout.dictionary
    got = {m.id: (m.x_m, m.y_m, m.side_m, m.angle_rad) for m in scene.markers}
    want = {m.id: (m.x_m, m.y_m, m.side_m, m.angle_rad) for m in layout.case}
    assert got == want
    assert {(d.marker_id, d.wheel, d.marker_side_m) for d in scene.dials} == {
        (d.id, d.wheel, d.side_m) for d in layout.discs
    }


def _detect(image: np.ndarray) -> dict[int, np.ndarray]:
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    corners, ids, _ = cv2.aruco.ArucoDetector(d).detectMarkers(image)
    if ids is None:
        return {}
    return {int(i): c.reshape(4, 2) for i, c in zip(ids.ravel(), corners, strict=True)}


@pytest.mark.parametrize("spec", [CameraSpec(), CameraSpec(tilt_deg=8, k1=-0.15, noise=3)])
def test_rendered_markers_sit_where_the_geometry_puts_them(spec: CameraSpec) -> None:
    r = Renderer(spec)
    state = BodyState(0.0, 0.03, -0.02, 0.7, 1.1, -2.0)
    image = r.render([state], rng=np.random.default_rng(1))
    assert image.shape == (spec.height_px, spec.width_px) and image.dtype == np.uint8
    found, truth = _detect(image), r.marker_corners(state)
    assert set(found) == set(truth) == {0, 1, 2, 3, 10, 11}
    for i, quad in found.items():  # ArUco's unrefined corners: within about a pixel
        assert np.abs(quad - truth[i]).max() < 1.6, i


def test_motion_blur_spreads_a_moving_body_only() -> None:
    r = Renderer(CameraSpec(noise=0, exposure_s=1 / 60))
    a, b = BodyState(0, 0, 0, 0, 0, 0), BodyState(1 / 60, 0.004, 0, 0, 0, 0)
    still = r.render([a, a], t0_s=0.0, t1_s=1 / 60)
    moving = r.render([a, b], t0_s=0.0, t1_s=1 / 60)
    sharp = r.render([BodyState(0, 0.002, 0, 0, 0, 0)])
    # motion along x smooths the edges across x (their gradient), not those along it
    box = (slice(150, 330), slice(200, 440))

    def energy(im: np.ndarray, axis: int) -> float:
        return float((np.diff(im[box].astype(float), axis=axis) ** 2).sum())

    assert energy(moving, 1) < 0.7 * energy(sharp, 1)
    assert energy(moving, 0) > 0.8 * energy(sharp, 0)
    assert np.array_equal(still, r.render([a]))  # nothing moves, nothing blurs


def _open_sim(**camera: object) -> tuple[Rig, LiveCamera]:
    rig = Rig.open("sim://?lockstep=1")
    spec = spec_from_assignments([f"{k}={v}" for k, v in camera.items()])
    return rig, attach(rig.port, spec)


def _consume(rig: Rig, cam: LiveCamera, n: int, duty: float = 0.0) -> list:  # type: ignore[type-arg]
    """``n`` frames read on a thread of their own (as a pose source does) while the rig runs."""
    frames = []
    done = threading.Event()

    def consume() -> None:
        while len(frames) < n:
            f = cam.read(5.0)
            if f is None:
                break
            frames.append(f)
        cam.close()  # a consumer that is done says so: a lockstep device then runs on
        done.set()

    t = threading.Thread(target=consume)
    try:
        t.start()
        if duty:
            rig.set_duty(duty, 0.0)
        rig.wait_for(done.is_set, 10.0)
        assert isinstance(rig.port.link.device, CameraTap)  # type: ignore[attr-defined]
    finally:
        cam.close()
        t.join(5)
        rig.close()
    return frames


def test_live_camera_in_lockstep_takes_every_frame_at_its_time() -> None:
    rig, cam = _open_sim(size="160x120", fps=30, exposure_s=0.004)
    frames = _consume(rig, cam, 20, duty=-1.0)
    idx = [f.index for f in frames]
    assert len(frames) == 20 and idx == list(range(idx[0], idx[0] + 20))  # none missed
    assert all(math.isclose(f.t_s, f.index / 30) for f in frames)
    assert all(f.image.shape == (120, 160) for f in frames)
    # the truth of each frame is the body's at the middle of its exposure
    assert all(abs(f.t_dev_s - f.truth.t_s) < 1e-9 for f in frames)
    assert frames[-1].truth.x_m > frames[0].truth.x_m  # the body moved (duty -1: towards +x)


def test_live_camera_drops_frames_when_asked() -> None:
    rig, cam = _open_sim(size="80x60", fps=100, drop_rate=0.5, seed=4)
    got = [f.index for f in _consume(rig, cam, 30)]
    assert cam.dropped > 5 and len(got) == 30 and len(set(got)) == len(got)
    assert max(got) - min(got) + 1 > len(got)  # there are gaps


def test_attach_refuses_a_port_without_a_simulated_body() -> None:
    with pytest.raises(UsageError, match="camera:sim films the simulated rig"):
        attach(object(), CameraSpec())


class _PinDevice:
    """A device core whose sync LED pin is lit from tick 100 to tick 150 (device time 0.1 s to
    0.15 s); its body stands still."""

    tick_s = 0.001

    def __init__(self) -> None:
        self.ticks = 0
        self.sync_led = False
        self.body = self

    def truth(self) -> BodyState:
        return BodyState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def feed(self, data: bytes) -> None:
        pass

    def step(self) -> None:
        self.sync_led = 100 <= self.ticks < 150  # set at the tick's start, as the firmware does
        self.ticks += 1

    def drain(self) -> bytes:
        return b""


def test_the_camera_sees_the_devices_own_sync_pin() -> None:
    """A device with a sync LED (docs/protocol.md 3.1): the camera films its pin, each edge at
    the start of the tick in which it changed."""
    spec = spec_from_query("size=80x60&fps=100&exposure_s=0.004&noise=0")
    cam = LiveCamera(spec, lockstep=False, start_index=0)
    tap = CameraTap(_PinDevice(), cam)
    frames = []
    for _ in range(300):
        tap.step()
        while (f := cam.read(0.0)) is not None:
            frames.append(f)
    assert isinstance(cam.led, LedRecorder) and cam.led.toggles_s == [0.1, 0.15]
    lit = {f.index: f.led for f in frames}
    # frame k is exposed 4 ms around k/100 s: frames 11..14 wholly lit, 10 and 15 half
    assert lit[12] == 1.0 and lit[16] == 0.0 and lit[9] == 0.0
    assert abs(lit[10] - 0.5) < 1e-9 and abs(lit[15] - 0.5) < 1e-9
