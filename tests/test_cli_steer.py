"""``eccbridge goto --x/--y`` and ``eccbridge follow`` in-process on the lockstep rig."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from click.testing import CliRunner

from eccbridge.cli import main
from eccbridge.studies.motion_table import build_motion_table
from sim_backend.model.planar_params import PlanarParams

SIM = "sim://?lockstep=1&mu=0.35"
EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "paths"


def invoke(*args: str) -> tuple[int, str, str]:
    res = CliRunner().invoke(main, list(args))
    return res.exit_code, res.stdout, res.stderr


def test_goto_a_pose_summary_csv_and_a_saved_table(tmp_path: Path) -> None:
    table = tmp_path / "table.toml"
    table.write_text(build_motion_table(PlanarParams(mu=0.35)).to_toml())
    path = tmp_path / "goto.csv"
    code, out, err = invoke("goto", "--port", SIM, "--x", "0.05", "--y", "0.05", "--heading",
                            "45", "--motion-table", str(table), "--csv", str(path))  # fmt: skip
    assert code == 0, err
    assert "target: (+0.0500 m, +0.0500 m, +45.0 deg)" in out
    error_mm = float(out.split("error: ")[1].split(" mm")[0])
    heading = float(out.split("heading ")[1].split(" deg")[0])
    assert error_mm <= 10.0 and abs(heading) <= 5.0
    assert "step(s)" in out and "goto (+0.0500, +0.0500): t" in err  # progress on stderr
    with path.open() as f:
        rows = list(csv.DictReader(f))
    assert rows and float(rows[-1]["duty0"]) == 0.0 and float(rows[-1]["duty1"]) == 0.0


def test_follow_a_short_path_from_toml(tmp_path: Path) -> None:
    """(The square itself is followed in test_control_planar.py.)"""
    path = tmp_path / "l.toml"
    path.write_text("[[waypoint]]\nx_m = 0\ny_m = 0\n[[waypoint]]\nx_m = 0.06\ny_m = 0\n"
                    "[[waypoint]]\nx_m = 0.06\ny_m = 0.04\n")  # fmt: skip
    code, out, err = invoke("follow", str(path), "--port", SIM, "--no-progress")
    assert code == 0, err
    assert "3 waypoints, 0.100 m" in out and "end: (+0.0600 m, +0.0400 m)" in out
    rms = float(out.split("cross-track: rms ")[1].split(" mm")[0])
    error = float(out.split("error ")[1].split(" mm")[0])
    assert rms < 15.0 and error <= 10.0 and err == ""


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["goto", "--port", SIM, "--target", "0.1", "--x", "0.1", "--y", "0"], "either --target"),
        (["goto", "--port", SIM], "either --target"),
        (["goto", "--port", SIM, "--x", "0.1"], "--x and --y go together"),
        (["goto", "--port", SIM, "--x", "0.1", "--y", "nan"], "finite"),
        (["goto", "--port", SIM, "--x", "0", "--y", "0", "--heading-tolerance", "0"],
         "--heading-tolerance must be in (0, 180)"),
        (["goto", "--port", SIM, "--x", "0", "--y", "0", "--tolerance", "-1"],
         "tolerance must be > 0"),
        (["goto", "--port", SIM, "--x", "0", "--y", "0", "--motion-table", "/nonexistent.toml"],
         "cannot read motion table"),
        (["goto", "--port", SIM, "--x", "0", "--y", "0", "--motion-table", "t.toml",
          "--model-param", "mu=0.3"], "has no effect with --motion-table"),
        (["goto", "--port", SIM, "--x", "0", "--y", "0", "--model-param", "nope=1"],
         "unknown planar parameter"),
        (["follow", "/nonexistent.csv", "--port", SIM], "cannot read path"),
        (["follow", "/dev/full", "--port", SIM], "path /dev/full is larger than 16 MiB"),
        (["follow", "/bin/sh", "--port", SIM], "path /bin/sh is not a text file"),
        (["goto", "--port", SIM, "--x", "0", "--y", "0", "--motion-table", "/dev/zero"],
         "motion table /dev/zero is larger than 16 MiB"),
        (["sim", "--params", "/dev/full"], "parameter file /dev/full"),
        (["follow", str(EXAMPLES / "square.csv"), "--port", SIM, "--lookahead", "0"],
         "lookahead must be > 0"),
    ],
)  # fmt: skip
def test_bad_inputs_are_one_line_exit_2(args: list[str], needle: str) -> None:
    code, _, err = invoke(*args)
    assert code == 2 and err.count("\n") == 1 and needle in err, err
    assert err.startswith("eccbridge: error: ")


def test_a_timeout_is_one_line_exit_7() -> None:
    code, _, err = invoke("goto", "--port", SIM, "--x", "0.3", "--y", "0.2", "--timeout", "2",
                          "--no-progress")  # fmt: skip
    assert code == 7 and err.count("\n") == 1 and "not reached within 2 s" in err, err


LIGHT = "sim://?lockstep=1&m_case_kg=0.3"
"""A case so light that one wheel at full duty lifts a foot within about a second."""


@pytest.mark.parametrize(
    "args",
    [
        ["goto", "--port", LIGHT, "--target", "0.05"],
        ["goto", "--port", LIGHT, "--x", "0.05", "--y", "0", "--model-param", "m_case_kg=0.825"],
        ["follow", str(EXAMPLES / "square.csv"), "--port", LIGHT, "--model-param",
         "m_case_kg=0.825"],
    ],
    ids=["goto-target", "goto-xy", "follow"],
)  # fmt: skip
def test_a_stopped_model_ends_with_the_summary_an_ended_line_and_exit_6(
    args: list[str], tmp_path: Path
) -> None:
    """Issue 15.1 for the controllers: the summary says how the run ended, the exit is not 0."""
    out_csv = tmp_path / "ended.csv"
    code, out, err = invoke(*args, "--timeout", "20", "--no-progress", "--csv", str(out_csv))
    assert code == 6, (out, err)
    ended = [line for line in out.splitlines() if line.startswith("ended: ")]
    assert len(ended) == 1 and "the simulated model stopped at device time" in ended[0]
    assert "reached: (" in out or "reached: +" in out  # the summary came first
    rows = len(out_csv.read_text().splitlines()) - 1
    assert rows > 0 and f"({rows} rows)" in out
    assert err.splitlines()[-1].startswith("eccbridge: error: ") and "model stopped" in err
