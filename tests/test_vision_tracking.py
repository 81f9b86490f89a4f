"""``eccbridge track`` on simulated video: accuracy over the paper's runs, sync, recordings.

The videos are made once per module by ``eccbridge track simulate`` (the simulated camera on the
lockstep virtual device, 640x480 at 60 fps, default noise and exposure), each with a short clip
of the rig standing at its start for the calibration, as a user would film it.
"""

from __future__ import annotations

import csv
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

pytest.importorskip("cv2")  # the vision extra; ./dev test installs it, so this never skips

from rerun_readback import entity_rows

from eccbridge.cli import main
from eccbridge.protocol.sync import sync_intervals

sys.path.insert(0, str(Path(__file__).parent / "conformance"))
from backends import firmware_elf

PROFILES = Path(__file__).resolve().parents[1] / "examples" / "profiles"
# Each run's camera looks at the middle of where that run goes (the forth run travels 0.19 m
# along x, the rotate run turns 104 degrees and drifts 0.16 m), as one sets up a camera.
CAMERAS = {"forth": ("centre_x_m=0.095",), "rotate": ("centre_x_m=-0.045", "centre_y_m=-0.065")}


def invoke(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(main, list(args))
    return result.exit_code, result.stdout, result.stderr


@dataclass
class Filmed:
    video: Path
    truth: Path
    run: Path
    calib: Path


def film(tmp: Path, name: str, camera: tuple[str, ...], profile: str, led: bool) -> Filmed:
    opts = [x for c in camera for x in ("--camera", c)]
    still = tmp / f"{name}-still.avi"
    code, _, err = invoke("track", "simulate", "--out", str(still), "--still", "0.5", *opts)
    assert code == 0, err
    calib = tmp / f"{name}.toml"
    code, _, err = invoke(
        "track", "calibrate", str(still), "--out", str(calib), *(["--led", "auto"] if led else [])
    )
    assert code == 0, err
    video, run = tmp / f"{name}.avi", tmp / f"{name}.csv"
    code, _, err = invoke(
        "track", "simulate", "--out", str(video), "--profile", profile, "--run", str(run), *opts
    )
    assert code == 0, err
    return Filmed(video, video.with_suffix(".truth.csv"), run, calib)


def accuracy(out: str) -> tuple[float, float, float, float]:
    m = re.search(r"position RMS ([\d.]+) mm, heading RMS ([\d.]+) deg", out)
    w = re.search(r"worst frame: (\d+) position ([\d.]+) mm; frame (\d+) heading ([\d.]+) deg", out)
    assert m and w, out
    return float(m[1]), float(m[2]), float(w[2]), float(w[4])


def true_offset(truth: Path) -> float:
    """The simulated camera's clock against the run's: camera time minus device time."""
    with truth.open() as fh:
        row = next(r for r in csv.DictReader(fh) if r["dropped"] == "0")
    return float(row["t_cam_s"]) - float(row["t_dev_s"])


@pytest.mark.parametrize("run", ["forth", "rotate"])
def test_tracked_pose_against_true_pose(run: str, tmp_path: Path) -> None:
    """Each paper run, tracked and put on the run's device time in one pass: the forth run's
    calibration has no LED (the clock comes from the wheel's disc marker against its encoder),
    the rotate run's has one (the clock from its pattern) and is recorded for Rerun."""
    f = film(tmp_path, run, CAMERAS[run], str(PROFILES / f"{run}.toml"), led=run == "rotate")
    merged, rrd = tmp_path / "merged.csv", tmp_path / "t.rrd"
    save = ["--save", str(rrd)] if run == "rotate" else []
    code, out, err = invoke(
        "track",
        str(f.video),
        "--calib",
        str(f.calib),
        "--csv",
        str(merged),
        "--truth",
        str(f.truth),
        "--run",
        str(f.run),
        *save,
    )
    assert code == 0, err
    print(f"{run}: {out}")
    pos_rms, head_rms, pos_worst, head_worst = accuracy(out)
    assert pos_rms <= 0.5 and head_rms <= 0.5
    assert pos_worst < 2.0 and head_worst < 2.0  # the worst frame is reported, and not wild
    with merged.open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["source"] == "camera"]
    with f.truth.open() as fh:
        truth = list(csv.DictReader(fh))
    assert len(rows) == len(truth) and all(r["cam_status"] == "ok" for r in rows)
    # the body really moved as the paper's run does: not a still rig tracked well
    x = np.array([float(r["cam_x_m"]) for r in rows])
    th = np.array([float(r["cam_theta_rad"]) for r in rows])
    if run == "forth":
        assert x[-1] - x[0] > 0.15
    else:
        assert math.degrees(th[0] - th[-1]) > 90
    # the eccentric's disc marker gives its angle, as the truth has it (to a few degrees)
    wheel = "phi0_rad" if run == "forth" else "phi1_rad"
    seen = np.array([float(r[f"cam_{wheel}"]) for r in rows])
    true = np.array([float(t[wheel]) for t in truth])
    ok = np.isfinite(seen)
    assert ok.mean() > 0.8
    assert np.degrees(np.sqrt(np.mean((seen[ok] - true[ok]) ** 2))) < 5.0
    method = "led" if run == "rotate" else "wheel"
    m = re.search(rf"sync \({method}[^)]*\): camera clock ([+-][\d.]+) s off", out)
    assert m, out
    # the LED to a millisecond; the wheel to a few (encoder counts, one frame's motion)
    assert abs(float(m[1]) - true_offset(f.truth)) < (1e-3 if run == "rotate" else 4e-3)
    if run == "rotate":
        _check_recording(rrd)


SMALL = ("--camera", "size=320x240")


@pytest.fixture(scope="module")
def led_calibration(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The calibration clip: the rig at rest on the virtual device, its sync LED blinking (the
    device's own output), the LED found in it. The firmware's rig is the same scene."""
    tmp = tmp_path_factory.mktemp("led")
    still = tmp / "still.avi"
    code, _, err = invoke("track", "simulate", "--out", str(still), "--still", "0.6", *SMALL)
    assert code == 0, err
    calib = tmp / "c.toml"
    code, _, err = invoke("track", "calibrate", str(still), "--out", str(calib), "--led", "auto")
    assert code == 0, err
    return calib


def read_sync(path: Path) -> tuple[np.ndarray, np.ndarray]:
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    return np.array([float(r["t_s"]) for r in rows]), np.array([int(r["lit"]) for r in rows])


def fitted_clock(out: str) -> tuple[float, float]:
    m = re.search(r"sync \(led[^)]*\): camera clock ([+-][\d.]+) s off, drift ([+-]\d+) ppm", out)
    assert m, out
    return float(m[1]), float(m[2])


@pytest.mark.parametrize("device", ["virtual", "firmware"])
def test_sync_recovers_a_camera_clock_off_and_drifting(
    device: str, led_calibration: Path, tmp_path: Path
) -> None:
    """Camera 3.7 s ahead and 200 ppm fast, filming the device's own sync output (SET_SYNC on
    the virtual device, the real pin A0 of the firmware in simavr): the video's LED fitted to
    the SYNC_EDGE events that ``track simulate`` recorded as the run's sync file (on the virtual
    device with one edge taken out of it, as if its EVENT had been lost on the line)."""
    port = (
        "sim://?lockstep=1"
        if device == "virtual"
        else f"sim://?firmware={firmware_elf()}&lockstep=1"
    )
    seconds = "6" if device == "virtual" else "3"  # simavr films at a quarter of the speed
    opts = [*SMALL, "--camera", "offset_s=3.7", "--camera", "drift_ppm=200"]
    video, run = tmp_path / "v.avi", tmp_path / "run.csv"
    code, out, err = invoke(
        "track", "simulate", "--out", str(video), "--still", seconds, "--run", str(run),
        "--port", port, *opts,
    )  # fmt: skip
    assert code == 0, err
    assert re.search(r"sync output: \d+ edges \(0 lost\)", out), out
    # the sync file is the device's pattern: the seed's intervals (ms ticks), on, off, on...
    t, lit = read_sync(run.with_suffix(".sync.csv"))
    assert lit[0] == 0 and (lit[1:] == (np.arange(len(lit) - 1) % 2 == 0)).all()
    intervals = np.round(np.diff(t[1:]) * 1000).astype(int)
    assert intervals.tolist() == list(sync_intervals(1, len(intervals)))
    if device == "virtual":  # an edge whose EVENT was lost: the others keep their levels
        sync = run.with_suffix(".sync.csv")
        lines = sync.read_text().splitlines()
        sync.write_text("\n".join(lines[:10] + lines[11:]) + "\n")
    merged = tmp_path / "merged.csv"
    code, out, err = invoke(
        "track", str(video), "--calib", str(led_calibration), "--run", str(run),
        "--csv", str(merged),
    )  # fmt: skip
    assert code == 0, err
    # the truth: each frame's camera time against its device time on the run's axis
    with video.with_suffix(".truth.csv").open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["dropped"] == "0"]
    t_dev = np.array([float(r["t_dev_s"]) for r in rows])
    t_cam = np.array([float(r["t_cam_s"]) for r in rows])
    rate, offset = np.polyfit(t_dev, t_cam, 1)
    assert abs((rate - 1) * 1e6 - 200) < 1 and abs(offset - 3.7) < 0.5  # what was simulated
    fit_offset, fit_drift = fitted_clock(out)
    print(device, out, f"true offset {offset:.5f} s, drift {(rate - 1) * 1e6:.1f} ppm")
    assert abs(fit_offset - offset) < 1e-3
    assert abs(fit_drift - (rate - 1) * 1e6) < 50
    with merged.open() as fh:
        kinds = {r["source"] for r in csv.DictReader(fh)}
    assert kinds == {"run", "camera"}


def _check_recording(rrd: Path) -> None:
    """Frames with their markers, the tracked pose beside the true one, and the run."""
    entities = entity_rows(rrd)
    for e in (
        "/camera/image",
        "/camera/image/markers",
        "/rig/tracked",
        "/rig/true",
        "/rig/body",
        "/vision/pose",
        "/vision/error",
        "/telemetry/speed/w1",
    ):
        assert entities.get(e, 0) > 0, (e, sorted(entities))


def test_a_tilted_distorting_camera_calibrated_by_board_and_rig(tmp_path: Path) -> None:
    """6 degrees of tilt and a barrel lens: the lens from a ChArUco clip, the plane from the rig
    at rest (a homography on lens-corrected corners), then a short drive tracked."""
    cam = ("tilt_deg=6", "tilt_azimuth_deg=30", "k1=-0.12", "k2=0.02")
    opts = [x for c in cam for x in ("--camera", c)]
    board, lens = tmp_path / "board.avi", tmp_path / "lens.toml"
    assert invoke("track", "simulate", "--out", str(board), "--board", *opts)[0] == 0
    code, out, err = invoke(
        "track",
        "calibrate",
        str(board),
        "--out",
        str(lens),
        "--method",
        "charuco",
        "--board-origin",
        "-0.14,0.10",
    )
    assert code == 0, err
    still, calib = tmp_path / "still.avi", tmp_path / "c.toml"
    assert invoke("track", "simulate", "--out", str(still), "--still", "0.3", *opts)[0] == 0
    code, _, err = invoke(
        "track",
        "calibrate",
        str(still),
        "--out",
        str(calib),
        "--lens",
        str(lens),
        "--model",
        "homography",
    )
    assert code == 0, err
    video = tmp_path / "drive.avi"
    code, _, err = invoke(
        "track", "simulate", "--out", str(video), "--profile", "w0=duty:-1@2s", *opts
    )
    assert code == 0, err
    code, out, err = invoke(
        "track", str(video), "--calib", str(calib), "--truth", str(video.with_suffix(".truth.csv"))
    )
    assert code == 0, err
    pos_rms, head_rms, _, _ = accuracy(out)
    print(out)
    assert pos_rms <= 0.5 and head_rms <= 0.5
    code, out, err = invoke(
        "track", str(video), "--calib", str(lens), "--truth", str(video.with_suffix(".truth.csv"))
    )
    assert code == 0 and accuracy(out)[0] < 3.0  # the board alone: a plane from one flat view
