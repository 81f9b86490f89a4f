"""Bad input to the camera side: one clear line and the documented exit code, every time.

Unreadable and truncated videos, a video without the rig, calibrations that are broken or for
another camera size, a camera that does not open, OpenCV missing; and what must survive: a video
that breaks midway keeps every frame before the break tracked.
"""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

pytest.importorskip("cv2")  # the vision extra; ./dev test installs it, so this never skips

from eccbridge.cli import main
from eccbridge.vision import calibration as cal
from eccbridge.vision.errors import CalibrationError

SMALL = ("--camera", "size=320x240")


def invoke(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(main, list(args))
    return result.exit_code, result.stdout, result.stderr


def one_line(err: str, code: int, expected: int, needle: str) -> None:
    assert code == expected, err
    assert err.startswith("eccbridge: error: ") and err.count("\n") == 1, err
    assert needle in err, err


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A one-second 320x240 video of the rig at rest, and its calibration."""
    tmp = tmp_path_factory.mktemp("small")
    video, calib = tmp / "still.avi", tmp / "c.toml"
    assert invoke("track", "simulate", "--out", str(video), "--still", "1.0", *SMALL)[0] == 0
    code, _out, err = invoke("track", "calibrate", str(video), "--out", str(calib))
    assert code == 0, err
    return video, calib


def test_unreadable_video(tmp_path: Path, small: tuple[Path, Path]) -> None:
    junk = tmp_path / "junk.avi"
    junk.write_bytes(b"not a video at all " * 100)
    code, _, err = invoke("track", str(junk), "--calib", str(small[1]))
    one_line(err, code, 2, "not a video")
    code, _, err = invoke("track", str(tmp_path / "none.avi"), "--calib", str(small[1]))
    one_line(err, code, 2, "no such video file")


def test_truncated_video_keeps_every_frame_before_the_break(
    tmp_path: Path, small: tuple[Path, Path]
) -> None:
    video, calib = small
    data = video.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) // 2])
    track = tmp_path / "t.csv"
    code, _out, err = invoke("track", str(cut), "--calib", str(calib), "--csv", str(track))
    one_line(err, code, 2, "breaks after frame")
    assert "frames before it are tracked in" in err
    with track.open() as fh:
        rows = list(csv.DictReader(fh))
    whole = 61  # frames in the one-second clip (60 fps, and the first)
    assert 0.3 * whole < len(rows) < 0.7 * whole
    assert all(r["status"] == "ok" for r in rows[:-1])  # the last may be half decoded


def test_no_marker_in_any_frame(tmp_path: Path, small: tuple[Path, Path]) -> None:
    away = tmp_path / "away.avi"  # the camera looks at bare floor, 3 m from the rig
    code, _, err = invoke(
        "track",
        "simulate",
        "--out",
        str(away),
        "--still",
        "0.3",
        *SMALL,
        "--camera",
        "centre_x_m=3",
    )
    assert code == 0, err
    track = tmp_path / "t.csv"
    code, _, err = invoke("track", str(away), "--calib", str(small[1]), "--csv", str(track))
    one_line(err, code, 9, "no case marker")
    with track.open() as fh:
        assert {r["status"] for r in csv.DictReader(fh)} == {"lost"}  # rows, marked lost
    code, _, err = invoke("track", "calibrate", str(away), "--out", str(tmp_path / "c.toml"))
    one_line(err, code, 9, "no calibration marker found")


def test_calibration_for_another_camera_size(tmp_path: Path, small: tuple[Path, Path]) -> None:
    big = tmp_path / "big.avi"
    assert invoke("track", "simulate", "--out", str(big), "--still", "0.1")[0] == 0
    code, _, err = invoke("track", str(big), "--calib", str(small[1]))
    one_line(err, code, 2, "the calibration is for 320x240 pictures")
    code, _, err = invoke(
        "goto",
        "--port",
        "sim://?lockstep=1",
        "--target",
        "0.05",
        "--pose",
        "camera:sim",
        "--calib",
        str(small[1]),
    )
    one_line(err, code, 2, "the calibration is for 320x240 pictures, camera:sim is 640x480")


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (lambda t: t.replace("version = 1", "version = 7"), "version must be 1"),
        (lambda t: t.replace("homography = [[", "homography = [[[", 1), "not a valid TOML"),
        (lambda t: t.replace("width_px = 320", 'width_px = "wide"'), "missing or bad entry"),
        (
            lambda t: t + "\n[[layout.case]]\nid = 1\nx_m = 0\ny_m = 0\nside_m = 0.03\n",
            "marker ids must be distinct",
        ),
        (
            lambda t: "\n".join(x for x in t.splitlines() if not x.startswith("homography")),
            "homography must be 3x3",
        ),
    ],
)
def test_broken_calibration_files(tmp_path: Path, small: tuple[Path, Path], edit, needle) -> None:  # type: ignore[no-untyped-def]
    bad = tmp_path / "bad.toml"
    bad.write_text(edit(small[1].read_text()))
    with pytest.raises(CalibrationError, match=needle):
        cal.load(bad)
    code, _, err = invoke("track", str(small[0]), "--calib", str(bad))
    one_line(err, code, 2, needle)


def test_calibration_file_round_trips(tmp_path: Path, small: tuple[Path, Path]) -> None:
    c = cal.load(small[1])
    assert c.method == "rig" and (c.width_px, c.height_px) == (320, 240)
    led = c.with_led(cal.LedRegion(300.5, 12.0, 3.0))
    led.save(tmp_path / "again.toml")
    back = cal.load(tmp_path / "again.toml")
    assert back.led == led.led and back.layout == c.layout
    assert (back.homography == c.homography).all() and back.residual_px == c.residual_px


def test_plain_scale_and_a_loose_marker(tmp_path: Path, small: tuple[Path, Path]) -> None:
    paper = cal.from_scale("60px=10mm", 640, 480)
    assert abs(paper.px_per_m - 6000) < 1e-6
    assert (paper.to_plane([[319.5 + 60, 239.5]]) - [[0.01, 0]]).__abs__().max() < 1e-12
    with pytest.raises(CalibrationError, match="like 60px=10mm"):
        cal.from_scale("60 pixels", 640, 480)
    # marker 1 of the rig, 30 mm, as a loose marker: its centre is the frame's origin
    code, _out, err = invoke(
        "track",
        "calibrate",
        str(small[0]),
        "--out",
        str(tmp_path / "m.toml"),
        "--method",
        "marker",
        "--marker",
        "1",
        "--marker-size",
        "30",
    )
    assert code == 0, err
    m, rig = cal.load(tmp_path / "m.toml"), cal.load(small[1])
    centre_px = rig.to_pixels([[-0.048, 0.045]])  # marker 1's centre in the rig's frame
    assert abs(m.to_plane(centre_px)).max() < 2e-4
    assert abs(m.px_per_m / rig.px_per_m - 1) < 0.02  # one 21 px marker sets the scale


def test_a_camera_that_does_not_open() -> None:
    code, _, err = invoke(
        "goto", "--port", "sim://?lockstep=1", "--target", "0.05", "--pose", "camera:57"
    )
    one_line(err, code, 3, "camera '57' does not open")


@pytest.mark.parametrize(
    ("pose", "needle"),
    [
        ("camera", "expected truth, camera:N, camera:sim or udp:PORT"),
        ("udp:port", "the UDP port must be a number"),
        ("udp:70000", "the UDP port must be in 1..65535"),
        ("lidar:1", "unknown source 'lidar'"),
        ("camera:sim?blur=1", "unknown simulated camera option 'blur'"),
    ],
)
def test_bad_pose_options(pose: str, needle: str) -> None:
    code, _, err = invoke("goto", "--port", "sim://?lockstep=1", "--target", "0.05", "--pose", pose)
    one_line(err, code, 2, needle)


def test_camera_sim_needs_an_in_process_simulated_rig() -> None:
    code, _, err = invoke(
        "goto",
        "--port",
        "loop://",
        "--target",
        "0.05",
        "--pose",
        "camera:sim",
        "--connect-timeout",
        "0.2",
    )
    assert code in (2, 3), err  # loop:// has no device to answer HELLO (3) or no body (2)
    assert err.count("\n") == 1


def test_without_opencv_one_line_names_the_extra(tmp_path: Path) -> None:
    code = (
        "import sys\n"
        "sys.modules['cv2'] = None  # as if opencv-python-headless were not installed\n"
        "from eccbridge.cli import main\n"
        f"main(['track', 'markers', '--out', {str(tmp_path / 'm.png')!r}])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 1, out.stderr
    assert out.stderr.count("\n") == 1 and "the 'vision' extra" in out.stderr
    assert "pip install 'eccbridge[vision]'" in out.stderr


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["track", "v.avi"], "Missing option '--calib'"),
        (["track", "markers"], "Missing option '--out'"),
        (["track", "markers", "--out", "sheet.svg"], "--out must end in .pdf or .png"),
        (["track", "calibrate", "v.avi", "--out", "c.toml", "--method", "lens"], "'lens' is not"),
        (["track", "simulate", "--out", "v.avi"], "exactly one of --profile, --still or --board"),
        (["track", "simulate", "--out", "v.avi", "--still", "1", "--port", "socket://x:1"],
         "--port must be an in-process sim:// URL"),
        (["goto", "--port", "sim://?lockstep=1", "--target", "0.05", "--calib", "c.toml"],
         "--calib goes with a camera"),
    ],
)  # fmt: skip
def test_bad_track_options_are_one_line(args: list[str], needle: str, tmp_path: Path) -> None:
    code, _, err = invoke(*[str(tmp_path / a) if a.endswith((".avi", ".toml", ".svg")) else a
                            for a in args])  # fmt: skip
    one_line(err, code, 2, needle)


def test_marker_sheet_prints_every_marker_at_its_size(tmp_path: Path) -> None:
    import cv2
    import numpy as np

    png, pdf = tmp_path / "m.png", tmp_path / "m.pdf"
    assert invoke("track", "markers", "--out", str(png), "--dpi", "150")[0] == 0
    code, out, err = invoke("track", "markers", "--out", str(pdf))
    assert code == 0 and "DICT_4X4_50" in out, err
    page = cv2.imread(str(png), cv2.IMREAD_GRAYSCALE)
    px_mm = 150 / 25.4
    assert abs(page.shape[1] / px_mm - 210) < 1 and abs(page.shape[0] / px_mm - 297) < 1  # A4
    assert b"pHYs" in png.read_bytes()[:100]  # the PNG says its resolution
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    det = cv2.aruco.ArucoDetector(d)
    sides: dict[int, float] = {}
    for image in (page, np.ascontiguousarray(page[:, ::-1])):  # the disc markers are mirrored
        corners, ids, _ = det.detectMarkers(image)
        for c, i in zip(corners, ids.ravel(), strict=True):
            q = c.reshape(4, 2)
            sides.setdefault(int(i), float(np.linalg.norm(q[1] - q[0])) / px_mm)
    assert set(sides) == {0, 1, 2, 3, 10, 11}
    for i, mm in sides.items():
        assert abs(mm - (30 if i < 10 else 20)) < 0.5, (i, mm)
    data = pdf.read_bytes()
    assert data.startswith(b"%PDF-1.4") and data.rstrip().endswith(b"%%EOF")
    xref = int(data.rsplit(b"startxref", 1)[1].split()[0])
    assert data[xref : xref + 4] == b"xref"  # the cross-reference table is where it says
