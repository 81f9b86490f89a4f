"""Rerun beyond a file: --connect to a running viewer, --recording-id, the wall-clock timeline,
and the logger's hand-built Arrow columns against the SDK's own."""

from __future__ import annotations

import math
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
import rerun_readback as rb
from cli_process import ECCBRIDGE, free_port, running_viewer
from click.testing import CliRunner

from eccbridge.cli import main
from eccbridge.errors import UsageError
from eccbridge.recording import rerun_logger as rl

SIM = "sim://?lockstep=1"
RUN = ["run", SIM, "--profile", "w0=duty:-1@1rev", "--no-progress"]


def invoke(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(main, list(args))
    return result.exit_code, result.stdout, result.stderr


@pytest.fixture
def viewer(tmp_path: Path) -> Iterator[tuple[int, Path]]:
    """A viewer that already runs: a headless Rerun gRPC proxy saving what reaches it."""
    port, got = free_port(), tmp_path / "viewer.rrd"
    with running_viewer(port, got):
        yield port, got


def _recordings(path: Path) -> dict[str, int]:
    """recording id -> encoder rows received, of an .rrd the viewer saved."""
    reader = rr.chunk.RrdReader(path)
    out: dict[str, int] = {}
    for store in reader.recordings():
        out[store.recording_id] = sum(
            c.num_rows for c in reader.stream(store=store)
            if c.entity_path == "/telemetry/encoder" and not c.is_static
        )  # fmt: skip
    return out


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_two_runs_side_by_side_in_one_running_viewer(
    viewer: tuple[int, Path], tmp_path: Path
) -> None:
    port, got = viewer
    for rid, url in (("run-a", f"rerun+http://127.0.0.1:{port}/proxy"), ("run-b", str(port))):
        rrd = tmp_path / f"{rid}.rrd"
        code, _, err = invoke(*RUN, "--connect", url, "--recording-id", rid, "--save", str(rrd))
        assert code == 0 and err == "", err  # reached: no warning
        assert rr.chunk.RrdReader(rrd).recordings()[0].recording_id == rid
        assert rb.verify(rrd).returncode == 0  # the file next to the live view is complete
    deadline = time.monotonic() + 20  # the proxy writes what it received: wait until it did
    while time.monotonic() < deadline:
        seen = _recordings(got) if got.exists() and got.stat().st_size else {}
        if seen.get("run-a", 0) > 10 and seen.get("run-b", 0) > 10:
            break
        time.sleep(0.2)
    assert seen.get("run-a", 0) > 10 and seen.get("run-b", 0) > 10, seen


def test_connect_to_nothing_warns_at_once_and_saves(tmp_path: Path) -> None:
    rrd = tmp_path / "n.rrd"
    start = time.monotonic()
    code, out, err = invoke(*RUN, "--connect", f"127.0.0.1:{free_port()}", "--save", str(rrd))
    elapsed = time.monotonic() - start
    assert code == 0 and "revolutions: w0 -1.0" in out
    assert err.count("\n") == 1 and err.startswith("eccbridge: warning: --connect: no viewer")
    assert f"saving {rrd}" in err
    assert elapsed < 30  # the SDK alone would block 5 s and then buffer without limit; a guard
    assert rb.verify(rrd).returncode == 0


@pytest.mark.parametrize("url", ["http://x:1/proxy", "rerun+http://host:9876/nope", "host:99999"])
def test_a_malformed_connect_url_is_a_usage_error(url: str) -> None:
    code, _, err = invoke(*RUN, "--connect", url)
    assert code == 2 and err.startswith("eccbridge: error: --connect") and err.count("\n") == 1
    with pytest.raises(UsageError):
        rl.viewer_url(url)
    # checked before the port is opened: a usage error, not the missing device's exit 3
    code, _, err = invoke("run", "/dev/nonexistent-eccbridge", "--profile",
                          "w0=duty:1@1s", "--connect", url)  # fmt: skip
    assert code == 2 and err.startswith("eccbridge: error: --connect")


def test_viewer_url_forms() -> None:
    assert rl.viewer_url("9877") == "rerun+http://127.0.0.1:9877/proxy"
    assert rl.viewer_url("lab-pc:9876") == "rerun+http://lab-pc:9876/proxy"
    assert rl.viewer_url("rerun+https://a.b/proxy") == "rerun+https://a.b/proxy"


def test_a_live_run_has_a_wall_clock_timeline(tmp_path: Path) -> None:
    rrd = tmp_path / "w.rrd"
    before = time.time()
    code, _, err = invoke(*RUN, "--save", str(rrd))
    after = time.time()
    assert code == 0, err
    walls: list[int] = []
    devices: list[int] = []
    for chunk in rr.chunk.RrdReader(rrd).stream():
        if chunk.entity_path == "/telemetry/encoder" and not chunk.is_static:
            batch = chunk.to_record_batch()
            walls += batch.column("wall_time").cast("int64").to_pylist()
            devices += batch.column("time").cast("int64").to_pylist()
    assert len(walls) == len(devices) > 10
    assert before * 1e9 <= min(walls) <= max(walls) <= after * 1e9  # when the samples arrived
    order = np.argsort(devices)
    assert np.all(np.diff(np.array(walls)[order]) >= 0)  # the two clocks agree on the order


def test_simulate_has_device_time_only(tmp_path: Path) -> None:
    rrd = tmp_path / "s.rrd"
    assert invoke("simulate", "--duration", "0.5", "--save", str(rrd))[0] == 0
    names = {n for c in rr.chunk.RrdReader(rrd).stream() if not c.is_static
             for n in c.to_record_batch().schema.names}  # fmt: skip
    assert "time" in names and "wall_time" not in names


def _components(path: Path, entity: str) -> list[tuple[str, str, dict[bytes, bytes], list[object]]]:
    out = []
    for chunk in rr.chunk.RrdReader(path).stream():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        for f in batch.schema:
            if ":" in f.name or f.name == "time":
                out.append((f.name, str(f.type), dict(f.metadata or {}),
                            batch.column(f.name).to_pylist()))  # fmt: skip
    return sorted(out, key=lambda c: c[0])


def test_row_batch_makes_the_sdks_own_chunks(tmp_path: Path) -> None:
    """The hand-built Arrow columns are what send_columns makes: types, metadata, values."""
    t = np.array([0.0, 0.5, 1.25])
    values = np.array([[1.0, 2.0], [3.0, math.nan], [5.0, 6.0]])
    strips = [np.array([[0, 0], [1, 1.5]]), np.array([[2, 2], [3, 3], [4, 4]])] * 3
    dots = np.array([[0.25, 0.5]] * 6)
    paths = {}
    for how in ("sdk", "ours"):
        rec = rr.RecordingStream("eccbridge-test")
        paths[how] = tmp_path / f"{how}.rrd"
        rec.set_sinks(rr.FileSink(str(paths[how])))
        if how == "sdk":
            index = [rr.TimeColumn("time", duration=t)]
            rec.send_columns("/s", indexes=index, columns=rr.Scalars.columns(scalars=values))
            rec.send_columns("/d", indexes=index, columns=[
                *rr.LineStrips2D.columns(strips=strips).partition([2, 2, 2]),
                *rr.Points2D.columns(positions=dots).partition([2, 2, 2]),
            ])  # fmt: skip
        else:
            rows = rl.RowBatch(t)
            rows.scalars("/s", values)
            rows.strips("/d", np.concatenate(strips), [len(s) for s in strips], [2, 2, 2])
            rows.points("/d", dots, [2, 2, 2])
            rows.send(rec)
        rec.disconnect()
    for entity in ("/s", "/d"):
        sdk, ours = _components(paths["sdk"], entity), _components(paths["ours"], entity)
        assert len(sdk) == len(ours) > 1
        for a, b in zip(sdk, ours, strict=True):
            assert a[:3] == b[:3]  # name, Arrow type, Rerun metadata
            assert str(a[3]) == str(b[3])  # values (NaN compares by its text)


def test_a_viewer_that_goes_away_costs_the_live_view_only(tmp_path: Path) -> None:
    """The run and its file go on; at most a warning at the end, none of Rerun's own lines."""
    port, rrd, csv_path = free_port(), tmp_path / "g.rrd", tmp_path / "g.csv"
    with running_viewer(port):
        proc = subprocess.Popen(
            [ECCBRIDGE, "run", SIM, "--profile", "w0=duty:-1@4s", "--no-progress",
             "--connect", str(port), "--save", str(rrd), "--csv", str(csv_path)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        deadline = time.monotonic() + 30  # a guard against a hang, not an assertion on speed
        while time.monotonic() < deadline and proc.poll() is None:
            if csv_path.exists() and csv_path.read_text().count("\n") > 20:
                break  # streaming to the viewer for a while: now it goes away
            time.sleep(0.05)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0 and "revolutions: w0" in out, err
    assert "no viewer listens" not in err  # it was reached
    assert all(line.startswith("eccbridge: warning: ") for line in err.splitlines()), err
    assert rb.verify(rrd).returncode == 0
    assert rb.read(rrd)["/telemetry/encoder"].t_ns.size > 250  # the whole run, ~76 Hz for 4 s
