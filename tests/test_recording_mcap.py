"""``--mcap FILE``: the signals as MCAP, read back with the mcap reader, on every way out."""

from __future__ import annotations

import csv
import json
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rerun_readback as rb
from cli_process import interrupt_a_run
from click.testing import CliRunner
from mcap.reader import make_reader

from eccbridge.cli import main
from eccbridge.recording import TelemetryTable
from eccbridge.recording.columns import BASE_COLUMNS, TRUTH_COLUMNS

ECCBRIDGE = str(Path(sys.executable).with_name("eccbridge"))
SIM = "sim://?lockstep=1"


def invoke(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(main, list(args))
    return result.exit_code, result.stdout, result.stderr


def read(path: Path) -> tuple[dict[str, list[dict[str, Any]]], dict[str, Any], dict[str, str]]:
    """topic -> messages (decoded, with their log time), the schemas, the metadata."""
    messages: dict[str, list[dict[str, Any]]] = defaultdict(list)
    schemas: dict[str, Any] = {}
    with path.open("rb") as fh:
        reader = make_reader(fh)
        for schema, channel, message in reader.iter_messages():
            assert schema is not None and schema.encoding == "jsonschema"
            assert channel.message_encoding == "json"
            schemas[channel.topic] = json.loads(schema.data)
            messages[channel.topic].append({**json.loads(message.data), "_log": message.log_time})
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return messages, schemas, meta.get("eccbridge", {})


def _check_against_csv(mcap: Path, csv_path: Path) -> int:
    msgs, schemas, _ = read(mcap)
    table = TelemetryTable.read_csv(csv_path)
    tel = msgs["/telemetry"]
    assert len(tel) == len(table) > 10  # every sample once
    for name in BASE_COLUMNS:
        np.testing.assert_allclose([m[name] for m in tel], table[name], rtol=1e-5, atol=1e-5)
    assert set(schemas["/telemetry"]["properties"]) == set(BASE_COLUMNS)
    assert schemas["/telemetry"]["properties"]["w0_rad_s"]["description"].endswith("[rad/s]")
    return len(tel)


def test_run_writes_the_same_signals(tmp_path: Path) -> None:
    csv_path, mcap = tmp_path / "r.csv", tmp_path / "r.mcap"
    before = time.time_ns()
    code, out, err = invoke(
        "run", SIM, "--profile", "w0=duty:-1@2rev", "--no-progress", "--csv", str(csv_path),
        "--mcap", str(mcap),
    )  # fmt: skip
    after = time.time_ns()
    assert code == 0, err
    assert f"mcap: {mcap}" in out
    n = _check_against_csv(mcap, csv_path)
    msgs, schemas, meta = read(mcap)
    truth, pose = msgs["/truth"], msgs["/pose"]
    assert len(truth) == len(pose) == n
    table = TelemetryTable.read_csv(csv_path)
    for name in TRUTH_COLUMNS:
        np.testing.assert_allclose([m[name] for m in truth], table[name], rtol=1e-5, atol=1e-6)
    assert all(m["normal_n"] > 5.0 for m in truth)  # the forces of the live sample are there
    assert schemas["/pose"]["title"] == "foxglove.PoseInFrame"
    assert pose[-1]["pose"]["position"]["x"] == pytest.approx(truth[-1]["x_m"])
    logs = [m["_log"] for m in msgs["/telemetry"]]
    assert before <= logs[0] <= logs[-1] <= after  # log time: the host's clock at arrival
    assert meta["command"] == "run" and meta["board"] == "virtual"


def test_simulate_and_replay(tmp_path: Path) -> None:
    csv_path, mcap = tmp_path / "s.csv", tmp_path / "s.mcap"
    code, _, err = invoke(
        "simulate", "--duration", "0.5", "--rate", "100", "--csv", str(csv_path),
        "--mcap", str(mcap),
    )  # fmt: skip
    assert code == 0, err
    msgs, schemas, meta = read(mcap)
    assert schemas["/model"]["properties"]["mode"] == {
        "type": "string",
        "description": "stick or slip",
    }
    model = msgs["/model"]
    assert len(model) == 51 and model[-1]["t_s"] == pytest.approx(0.5)
    assert model[10]["_log"] == round(model[10]["t_s"] * 1e9)  # no wall clock: device time
    assert {m["mode"] for m in model} <= {"stick", "slip"}
    assert meta["command"] == "simulate"
    replayed = tmp_path / "replayed.mcap"
    code, out, err = invoke("replay", str(csv_path), "--mcap", str(replayed))
    assert code == 0, err
    assert out == f"replayed 51 rows of a simulate CSV to {replayed}\n"
    assert not csv_path.with_suffix(".rrd").exists()  # --mcap alone: no .rrd beside it
    again, _, _ = read(replayed)
    assert [m["x_m"] for m in again["/model"]] == [m["x_m"] for m in model]


def test_replay_of_a_run_and_goto(tmp_path: Path) -> None:
    csv_path, mcap, rrd = tmp_path / "g.csv", tmp_path / "g.mcap", tmp_path / "g.rrd"
    code, _, err = invoke(
        "goto", SIM, "--target", "0.01", "--tolerance", "0.01", "--no-progress",
        "--csv", str(csv_path), "--mcap", str(mcap), "--save", str(rrd),
    )  # fmt: skip
    assert code == 0, err
    _check_against_csv(mcap, csv_path)
    assert rb.verify(rrd).returncode == 0  # both recorders side by side
    replayed = tmp_path / "gr.mcap"
    assert invoke("replay", str(csv_path), "--mcap", str(replayed))[0] == 0
    assert _check_against_csv(replayed, csv_path) > 10


def test_track_writes_the_run_and_the_camera_poses(tmp_path: Path) -> None:
    """``track --run --mcap --json``: the run's telemetry and one /camera message per frame on
    the run's device time (the merged CSV's camera rows), a pose per frame the case was seen."""
    pytest.importorskip("cv2")  # the vision extra; ./dev test installs it, so this never skips
    small = ["--camera", "size=320x240"]
    still, calib = tmp_path / "still.avi", tmp_path / "c.toml"
    assert invoke("track", "simulate", "--out", str(still), "--still", "0.3", *small)[0] == 0
    assert invoke("track", "calibrate", str(still), "--out", str(calib))[0] == 0
    video, run = tmp_path / "v.avi", tmp_path / "run.csv"
    code, _, err = invoke(
        "track", "simulate", "--out", str(video), "--profile", "w0=duty:-1@1s", "--run", str(run),
        *small,
    )  # fmt: skip
    assert code == 0, err
    merged, mcap = tmp_path / "m.csv", tmp_path / "t.mcap"
    code, out, err = invoke(
        "track", str(video), "--calib", str(calib), "--run", str(run), "--csv", str(merged),
        "--mcap", str(mcap), "--json",
    )  # fmt: skip
    assert code == 0, err
    doc = json.loads(out)
    assert doc["command"] == "track" and doc["mcap"] == str(mcap) and doc["csv"] == str(merged)
    assert doc["sync"].startswith("sync (")
    msgs, schemas, meta = read(mcap)
    assert meta["command"] == "track" and meta["sync"] == doc["sync"]
    assert len(msgs["/telemetry"]) == len(TelemetryTable.read_csv(run)) > 10
    camera = msgs["/camera"]
    assert len(camera) == doc["video"]["frames"] > 10
    assert len(msgs["/camera_pose"]) == doc["tracked"]["frames"] > 0.9 * len(camera)
    assert schemas["/camera"]["properties"]["x_m"]["description"].endswith("[m]")
    with merged.open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["source"] == "camera"]
    assert len(rows) == len(camera)
    np.testing.assert_allclose([m["t_s"] for m in camera], [float(r["t_s"]) for r in rows],
                               atol=1e-6)  # fmt: skip
    seen = [(m["x_m"], r["cam_x_m"]) for m, r in zip(camera, rows, strict=True) if r["cam_x_m"]]
    np.testing.assert_allclose([a for a, _ in seen], [float(b) for _, b in seen], atol=1e-6)


def test_lost_port_leaves_a_finished_file(tmp_path: Path) -> None:
    csv_path, mcap = tmp_path / "l.csv", tmp_path / "l.mcap"
    code, _, err = invoke(
        "run", SIM + "&disconnect_after_s=1", "--profile", "w0=duty:-1@5s", "--no-progress",
        "--csv", str(csv_path), "--mcap", str(mcap),
    )  # fmt: skip
    assert code == 3 and "lost sim://" in err and "warning" not in err
    assert _check_against_csv(mcap, csv_path) > 50


def test_ctrl_c_leaves_a_finished_file(tmp_path: Path) -> None:
    csv_path, mcap = tmp_path / "i.csv", tmp_path / "i.mcap"
    code, err = interrupt_a_run(
        ["--port", "sim://", "--profile", "w0=duty:-1@60s", "--no-progress", "--mcap", str(mcap)],
        csv_path,
    )
    assert code == 130 and err.strip() == "eccbridge: error: interrupted"
    _check_against_csv(mcap, csv_path)


def test_missing_extra_and_bad_path_are_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    code, _, err = invoke("simulate", "--duration", "0.1", "--mcap", str(tmp_path / "no/x.mcap"))
    assert code == 2 and err.startswith("eccbridge: error: cannot write") and err.count("\n") == 1
    monkeypatch.setitem(sys.modules, "mcap.writer", None)  # as if the extra were not installed
    for args in (["simulate", "--duration", "0.1"], ["run", SIM, "--profile", "w0=duty:1@1s"]):
        code, _, err = invoke(*args, "--mcap", str(tmp_path / "x.mcap"))
        assert code == 2 and err.count("\n") == 1
        assert "--mcap needs the mcap extra" in err and "eccbridge[mcap]" in err
    code, _, err = invoke("run", "/dev/nonexistent-eccbridge", "--profile", "w0=duty:1@1s",
                          "--mcap", str(tmp_path / "x.mcap"))  # fmt: skip
    assert code == 2 and "mcap extra" in err  # before the port is opened (else exit 3)
