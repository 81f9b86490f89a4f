"""A run fitted from what the tracker writes: the merged CSV of ``eccbridge track --run`` and a
track CSV in vision's own format (written by its writers from frames made up of the true pose,
some lost and one repeated), and a run filmed by the simulated camera and tracked end to end."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from identify_runs import IDENT_SHORT, TrueRig

from eccbridge.cli import main
from eccbridge.studies.identify import load_run
from eccbridge.vision.offline import (
    TrackResult,
    read_csv_columns,
    write_merged_csv,
    write_track_csv,
)
from eccbridge.vision.sync import ClockFit
from eccbridge.vision.tracker import Observation

FPS = 30.0
TOLERANCE = {"mu": 0.02, "M0_n_m": 0.03, "k_n_m_s": 0.05}  # the issue's
CLOCK = ClockFit(offset_s=1.25, rate=1.0 + 40e-6, method="led", points=20)
LOST = {10, 11, 50}
DUPLICATE = 80


def fit(*args: str) -> tuple[int, str, str]:
    res = CliRunner().invoke(main, ["fit", "--no-progress", *args])
    return res.exit_code, res.stdout, res.stderr


def _filmed(raw: Path) -> TrackResult:
    """Frames of the run's true pose on the camera's clock (the tracker's observations)."""
    with raw.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([float(r["t_s"]) for r in rows])
    x = np.array([float(r["x_m"]) for r in rows])
    y = np.array([float(r["y_m"]) for r in rows])
    rng = np.random.default_rng(5)
    result = TrackResult(size=(640, 480), fps=FPS)
    t_dev = np.arange(t[0], t[-1], 1.0 / FPS)
    for i, td in enumerate(t_dev):
        t_cam = float(CLOCK.offset_s + CLOCK.rate * td)
        if i in LOST:
            result.observations.append(Observation(i, t_cam, False))
            continue
        prev = result.observations[-1] if i == DUPLICATE else None
        xi, yi = (
            (prev.x_m, prev.y_m)
            if prev is not None
            else (
                float(np.interp(td, t, x) + rng.normal(0, 0.5e-3)),
                float(np.interp(td, t, y) + rng.normal(0, 0.5e-3)),
            )
        )
        obs = Observation(i, t_cam, True, xi, yi, 0.0, duplicate=prev is not None)
        result.observations.append(obs)
    return result


@pytest.fixture(scope="module")
def tracked(ident_run: tuple[TrueRig, Path], tmp_path_factory: pytest.TempPathFactory) -> dict:
    rig, noisy = ident_run
    raw = noisy.parent / "run.csv"  # the noise-free run the fixture recorded
    d = tmp_path_factory.mktemp("tracked")
    header, cols = read_csv_columns(raw, "run")
    for name in ("x_m", "y_m", "theta_rad"):  # the run itself has no pose: only the camera
        header.remove(name)
        del cols[name]
    telemetry = d / "telemetry.csv"
    with telemetry.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(zip(*(cols[h] for h in header), strict=True))
    result = _filmed(raw)
    merged = d / "merged.csv"
    write_merged_csv(merged, header, cols, result, CLOCK)
    on_device, on_video = d / "track.csv", d / "track-video.csv"
    write_track_csv(on_device, result, CLOCK)
    write_track_csv(on_video, result)
    return {
        "rig": rig,
        "telemetry": telemetry,
        "merged": merged,
        "track": on_device,
        "video": on_video,
        "frames": len(result.observations),
    }


def test_only_the_frames_the_tracker_saw_are_poses(tracked: dict) -> None:
    run = load_run(tracked["merged"])
    assert run.pose is not None and run.pose.source.endswith("(camera)")
    assert run.pose.t_s.size == tracked["frames"] - len(LOST) - 1  # lost and duplicate dropped
    assert run.counts0.size == load_run(tracked["telemetry"]).counts0.size  # the run's rows
    from_track = load_run(tracked["telemetry"], track=tracked["track"])
    assert from_track.pose is not None
    assert np.allclose(from_track.pose.t_s, run.pose.t_s, atol=2e-6)
    assert np.allclose(from_track.pose.x_m, run.pose.x_m)


def test_a_run_filmed_by_the_simulated_camera_is_fitted(
    ident_run: tuple[TrueRig, Path], tmp_path: Path
) -> None:
    """The whole chain as a rig owner runs it: film, calibrate, track on the run's clock, fit."""
    pytest.importorskip("cv2")  # the vision extra; ./dev test installs it, so this never skips
    rig = ident_run[0]
    port = ("--port", rig.url())
    still, calib = tmp_path / "still.avi", tmp_path / "calib.toml"
    video, run, merged = tmp_path / "run.avi", tmp_path / "run.csv", tmp_path / "merged.csv"
    for args in (
        ("track", "simulate", "--out", str(still), "--still", "0.5"),
        ("track", "calibrate", str(still), "--out", str(calib), "--led", "auto"),
        (
            "track",
            "simulate",
            "--out",
            str(video),
            "--profile",
            IDENT_SHORT,
            *port,
            "--run",
            str(run),
        ),
        ("track", str(video), "--calib", str(calib), "--run", str(run), "--csv", str(merged)),
    ):
        res = CliRunner().invoke(main, list(args))
        assert res.exit_code == 0, (args, res.stderr)
    code, out, err = fit(str(merged), "--json")
    assert code == 0, err
    assert load_run(merged).pose.source.endswith("(camera)")  # type: ignore[union-attr]
    for e in json.loads(out)["parameters"]:
        true = getattr(rig, e["name"])
        assert e["status"] == "fitted", e
        assert math.isclose(e["value"], true, rel_tol=TOLERANCE[e["name"]]), e
        assert e["low"] <= true <= e["high"], e


def test_a_track_on_video_time_is_one_line_naming_the_fix(tracked: dict) -> None:
    code, _out, err = fit(str(tracked["telemetry"]), "--track", str(tracked["video"]))
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "video time" in err and "eccbridge track VIDEO --run RUN.csv" in err
