"""``--json``: one JSON document on standard output; errors stay one line on standard error."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from eccbridge.cli import main
from eccbridge.cli.output import Report, plain
from eccbridge.protocol import PROTOCOL_VERSION

SIM = "sim://?lockstep=1"


def invoke(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(main, list(args))
    return result.exit_code, result.stdout, result.stderr


def document(*args: str) -> dict[str, Any]:
    code, out, err = invoke(*args, "--json")
    assert code == 0, err
    doc = json.loads(out)  # the whole of standard output is one document
    assert isinstance(doc, dict)
    return doc


def test_info() -> None:
    doc = document("info", SIM)
    assert doc["command"] == "info" and doc["board"] == "virtual"
    assert doc["protocol"] == PROTOCOL_VERSION and doc["counts_per_rev"] == 1920
    assert isinstance(doc["capabilities"], list) and "ground_truth" in doc["capabilities"]


def test_run(tmp_path: Path) -> None:
    csv = tmp_path / "r.csv"
    doc = document("run", SIM, "--profile", "w0=duty:-1@3rev", "--no-progress", "--csv", str(csv))
    assert doc["command"] == "run" and doc["profile"]["name"]
    assert doc["revolutions"]["w0"] == pytest.approx(-3.0, abs=0.05)
    assert doc["displacement"]["x_m"] > 0  # negative duty moves the case towards +x
    assert doc["frames"]["telemetry_lost"] == 0 and doc["errors"]["reconnects"] == 0
    assert doc["csv"] == {"path": str(csv), "rows": csv.read_text().count("\n") - 1}


def test_goto() -> None:
    doc = document("goto", SIM, "--target", "0.02", "--tolerance", "0.01", "--no-progress")
    assert doc["command"] == "goto" and doc["target_m"] == 0.02
    assert abs(doc["error_m"]) <= 0.01 and doc["loop"]["ticks"] > 0
    assert set(doc["jitter_s"]) == {"mean", "rms", "max"}


def test_sweep(tmp_path: Path) -> None:
    doc = document(
        "sweep", "--mu", "0.3", "--duty", "1", "--wheel", "long", "--revs", "1", "--workers", "1",
        "--out", str(tmp_path), "--no-progress",
    )  # fmt: skip
    assert doc["runs"] == 1 and doc["not_finished"] == 0
    assert Path(doc["files"]["csv"]).exists()
    (result,) = doc["results"]
    assert result["case"]["mu"] == 0.3 and result["status"] == "ok"
    assert math.isfinite(result["displacement_m"])


def test_errors_stay_one_line_on_stderr() -> None:
    code, out, err = invoke("run", SIM, "--profile", "w0=speed:99@1s", "--json")
    assert code == 2 and out == "" and err.count("\n") == 1
    code, out, err = invoke("info", "sim://?bogus=1", "--json")
    assert code == 2 and out == "" and err.startswith("eccbridge: error:")


def test_plain_values() -> None:
    assert plain({"a": math.nan, "b": (1, Path("x")), "c": math.inf}) == {
        "a": None, "b": [1, "x"], "c": None
    }  # fmt: skip
    report = Report("x")
    report.add("v", 1.5, "v: 1.5")
    report.note("a note")
    assert report.data == {"command": "x", "v": 1.5} and report.lines == ["v: 1.5", "a note"]
    with pytest.raises(TypeError):
        plain(object())


def test_run_with_a_camera_lists_the_pose_sources_summary(tmp_path: Path) -> None:
    """A camera pose source's own lines (frames, latency; the device's sync output) are a list
    in the document, as they are lines in the summary."""
    pytest.importorskip("cv2")  # the vision extra; ./dev test installs it, so this never skips
    doc = document(
        "run", SIM, "--profile", "w0=duty:-1@1s", "--pose", "camera:sim?size=320x240",
        "--csv", str(tmp_path / "r.csv"), "--no-progress",
    )  # fmt: skip
    summary = doc["pose_summary"]
    assert isinstance(summary, list) and len(summary) == 2, summary
    assert summary[0].startswith("camera:sim: ") and summary[1].startswith("sync output: ")


def test_goto_in_the_plane_and_follow(tmp_path: Path) -> None:
    from eccbridge.studies.motion_table import build_motion_table
    from sim_backend.model.planar_params import PlanarParams

    table = tmp_path / "table.toml"
    table.write_text(build_motion_table(PlanarParams(mu=0.35)).to_toml())
    doc = document("goto", SIM, "--x", "0.05", "--y", "0.0", "--motion-table", str(table),
                   "--no-progress")  # fmt: skip
    assert doc["command"] == "goto" and doc["target"]["x_m"] == 0.05
    assert doc["error_m"] <= 0.01 and doc["steps"] >= 1 and doc["loop"]["ticks"] > 0
    assert "ended" not in doc and doc["pose"]
    path = tmp_path / "l.toml"
    path.write_text("[[waypoint]]\nx_m = 0\ny_m = 0\n[[waypoint]]\nx_m = 0.05\ny_m = 0\n")
    doc = document("follow", str(path), "--port", SIM, "--no-progress")
    assert doc["command"] == "follow" and doc["path"]["waypoints"] == 2
    assert doc["error_m"] <= 0.01 and set(doc["cross_track_m"]) == {"rms", "max"}
