"""Runs the model cannot explain are flagged; bad input is one line naming what is missing.

Each case goes through ``eccbridge fit`` as a user would: the exit code and the one-line error
are what a script sees (8: the model does not explain the run; 2: the input cannot give what
was asked).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from click.testing import CliRunner
from identify_runs import TrueRig, record, with_pose_noise

from eccbridge.cli import main


def fit(*args: str) -> tuple[int, str, str]:
    res = CliRunner().invoke(main, ["fit", "--no-progress", *args])
    return res.exit_code, res.stdout, res.stderr


def rewrite(src: Path, dst: Path, change: dict[str, object]) -> Path:
    """A copy of a run CSV with columns dropped (value None) or rewritten (a function)."""
    with src.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    names = [n for n in rows[0] if change.get(n, True) is not None]
    with dst.open("w", newline="") as fh:
        w = csv.DictWriter(fh, names, lineterminator="\n", extrasaction="ignore")
        w.writeheader()
        for row in rows:
            for n, f in change.items():
                if f is not None and n in row:
                    row[n] = f(row)  # type: ignore[operator]
            w.writerow(row)
    return dst


@pytest.fixture(scope="module")
def turning_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The planar device with both wheels running: the body turns and moves sideways."""
    d = tmp_path_factory.mktemp("turning")
    rig = TrueRig(0.3, 0.341, 0.020, model="planar")
    raw = record(
        rig, "w0=duty:-1@2.5s;w1=duty:0.8@2.5s", d / "raw.csv", rate_hz=250, allow_model_error=True
    )
    return with_pose_noise(raw, d / "run.csv", 0.5e-3, 3)


def test_a_turning_planar_run_is_not_fitted_silently_by_the_line_model(turning_run: Path) -> None:
    code, out, err = fit(str(turning_run), "--out", str(turning_run.with_suffix(".toml")))
    assert code == 10, err
    assert err.startswith("eccbridge: error: the line model does not explain")
    assert "sideways" in err and len(err.strip().splitlines()) == 1
    assert "FAILED" in out  # the table and the checks are shown first
    assert not turning_run.with_suffix(".toml").exists()  # nothing to simulate with


def test_a_slipping_wheel_is_flagged_by_its_residuals(ident_run: tuple[TrueRig, Path]) -> None:
    _rig, run = ident_run
    cpr = 1920

    def slip(row: dict[str, str]) -> str:
        t = float(row["t_s"])  # from 2 s on the eccentric lags its shaft by 0.2 rev/s
        return str(int(row["enc0"]) + (round(0.2 * cpr * (t - 2.0)) if t > 2.0 else 0))

    bad = rewrite(run, run.with_name("slip.csv"), {"enc0": slip})
    code, out, err = fit(str(bad), "--json")
    assert code == 10
    assert "wheel's own equation does not hold" in err
    doc = json.loads(out)
    assert doc["explained"] is False
    failed = [c["name"] for c in doc["checks"] if not c["passed"]]
    assert any("stick phases" in n for n in failed)


def test_the_unchanged_run_passes_every_check(ident_run: tuple[TrueRig, Path]) -> None:
    _rig, run = ident_run
    code, out, err = fit(str(run), "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["explained"] and all(c["passed"] for c in doc["checks"])


@pytest.mark.parametrize(
    ("drop", "says"),
    [
        ("enc0", "has no column enc0 (needed for wheel 0's angle)"),
        ("duty0", "has no column duty0 (needed for wheel 0's motor duty)"),
        ("t_s", "has no column t_s"),
        ("x_m", "fitting mu needs the body's position"),
    ],
)
def test_missing_columns_are_one_line_exit_2(
    ident_run: tuple[TrueRig, Path], drop: str, says: str
) -> None:
    _rig, run = ident_run
    bad = rewrite(run, run.with_name(f"no-{drop}.csv"), {drop: None})
    code, out, err = fit(str(bad))
    assert code == 2 and out == ""
    assert err.startswith("eccbridge: error: ") and says in err
    assert len(err.strip().splitlines()) == 1


def test_no_motion_is_one_line_exit_2(ident_run: tuple[TrueRig, Path]) -> None:
    _rig, run = ident_run
    bad = rewrite(run, run.with_name("still.csv"), {"enc0": lambda r: "0"})
    code, _out, err = fit(str(bad))
    assert code == 2 and "no motion" in err and "encoder moved 0 counts" in err


def test_a_run_that_never_slides_cannot_give_mu(tmp_path: Path) -> None:
    # the swing alone: the wheel rises and settles, the case stays put
    rig = TrueRig(0.4, 0.341, 0.020)
    raw = record(rig, "w0=duty:0.5@0.8s+duty:0@0.6s", tmp_path / "raw.csv", rate_hz=250)
    run = with_pose_noise(raw, tmp_path / "run.csv", 0.5e-3, 1)
    code, out, err = fit(str(run))
    assert code == 2 and out == ""
    assert "mu cannot be identified" in err and "it must slide" in err
    # ... while the motor is identified by the same run
    code, out, err = fit(str(run), "--fit", "M0,k", "--json")
    assert code == 0, err
    est = {p["name"]: p for p in json.loads(out)["parameters"]}
    assert est["M0_n_m"]["low"] <= rig.M0_n_m <= est["M0_n_m"]["high"]
    assert est["mu"]["status"] == "fixed"


def test_a_weak_motor_that_cannot_turn_the_wheel_is_told_not_fitted(tmp_path: Path) -> None:
    rig = TrueRig(0.45, 0.8 * 0.341, 1.3 * 0.020)  # M0 < m1*a*g: the wheel only swings
    raw = record(
        rig, "w0=duty:0.5@0.6s+duty:0@0.5s+duty:-1@1.5s", tmp_path / "raw.csv", rate_hz=250
    )
    run = with_pose_noise(raw, tmp_path / "run.csv", 0.5e-3, 2)
    code, _out, err = fit(str(run))
    assert code == 2 and "mu cannot be identified" in err


def test_bad_track_and_bad_names(ident_run: tuple[TrueRig, Path], tmp_path: Path) -> None:
    _rig, run = ident_run
    track = tmp_path / "track.csv"
    track.write_text("t_video_s,x_m\n0.0,0.0\n0.1,0.0\n")
    code, _out, err = fit(str(run), "--track", str(track))
    assert code == 2 and "has no column t_s" in err and "on the run's clock" in err
    code, _out, err = fit(str(run), "--fit", "mu,friction")
    assert code == 2 and "'friction' is not one of them" in err
    code, _out, err = fit(str(tmp_path / "missing.csv"))
    assert code == 2 and "cannot read run" in err
