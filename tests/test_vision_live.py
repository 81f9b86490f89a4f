"""The camera as the control loop's pose source: goto on the real firmware in simavr with the
simulated camera as its only position, the marker lost mid-run, ``run --pose``, UDP poses."""

from __future__ import annotations

import bisect
import csv
import json
import re
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

pytest.importorskip("cv2")  # the vision extra; ./dev test installs it, so this never skips

from rerun_readback import entity_rows

import sim_backend.camera.live as sim_live
from eccbridge import protocol as p
from eccbridge.cli import main
from eccbridge.vision.udp import UdpPoseSource, parse_line

sys.path.insert(0, str(Path(__file__).parent / "conformance"))
from backends import firmware_elf

PROFILES = Path(__file__).resolve().parents[1] / "examples" / "profiles"


def invoke(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(main, list(args))
    return result.exit_code, result.stdout, result.stderr


def watch_camera(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """Keep the simulated link the camera is put on, to read the body's truth afterwards."""
    links: list[Any] = []
    real = sim_live.attach

    def attach(port: Any, *args: Any, **kwargs: Any) -> sim_live.LiveCamera:
        links.append(port.link)
        return real(port, *args, **kwargs)

    monkeypatch.setattr(sim_live, "attach", attach)
    return links


@pytest.mark.parametrize("target", [0.05, -0.05])
def test_goto_on_the_firmware_with_the_camera_alone(
    target: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    from sim_backend.avr.device import FirmwareDevice

    links = watch_camera(monkeypatch)
    port = f"sim://?firmware={firmware_elf()}&lockstep=1"
    code, out, err = invoke(
        "goto", "--port", port, "--target", str(target), "--pose", "camera:sim", "--no-progress"
    )
    assert code == 0, err
    tap = links[0].device
    assert isinstance(tap, sim_live.CameraTap) and isinstance(tap.inner, FirmwareDevice)
    if target > 0:  # the firmware in simavr sends no ground truth: the camera was all it had
        caps = invoke("info", port)[1]
        assert "capabilities:" in caps and "ground_truth" not in caps
    truth = tap.inner.body.truth()
    print(out, f"true x {truth.x_m:+.5f} m")
    assert abs(truth.x_m - target) <= 0.005  # the body itself, not what the camera says
    assert "simulated camera" in out
    m = re.search(r"frame-to-pose latency median ([\d.]+) ms", out)
    assert m and float(m[1]) < 50.0  # measured and reported (bench_tracking holds it < 10 ms)


def test_marker_lost_stops_the_wheels_and_says_why(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """The camera looks 15 cm behind the start: driving on, the body leaves its view."""
    links = watch_camera(monkeypatch)
    code, _, err = invoke(
        "goto",
        "--port",
        "sim://?lockstep=1",
        "--target",
        "0.3",
        "--pose",
        "camera:sim?centre_x_m=-0.15&size=320x240",
        "--pose-lost",
        "0.3",
        "--no-progress",
    )
    assert code == 9, err
    assert err.count("\n") == 1 and "the body was lost" in err and "wheels stopped" in err
    device = links[0].device.inner
    assert device.motor_duty == (0.0, 0.0)
    assert 0.05 < device.body.truth().x_m < 0.3  # it went some way, and was stopped early


def test_run_with_a_camera_adds_pose_columns_and_a_recording(tmp_path: Path) -> None:
    path, rrd = tmp_path / "run.csv", tmp_path / "run.rrd"
    code, out, err = invoke(
        "run",
        "--port",
        "sim://?lockstep=1",
        "--profile",
        str(PROFILES / "forth.toml"),
        "--duration",
        "2",
        "--pose",
        "camera:sim?size=320x240",
        "--csv",
        str(path),
        "--save",
        str(rrd),
        "--no-progress",
    )
    assert code == 0, err
    assert "camera:sim: " in out and "the case found in" in out
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    assert {"pose_x_m", "pose_y_m", "pose_theta_rad", "x_m"} <= set(rows[0])
    last = rows[-1]
    assert abs(float(last["pose_x_m"]) - float(last["x_m"])) < 0.003  # within a frame's motion
    assert float(last["x_m"]) > 0.02
    check_sync_file(path, rows, out)
    rows_of = entity_rows(rrd)
    for e in (
        "/camera/image",
        "/camera/image/markers",
        "/rig/tracked",
        "/rig/body",
        "/vision/latency",
    ):
        assert rows_of.get(e, 0) > 0, (e, sorted(rows_of))


def check_sync_file(run: Path, rows: list[dict[str, str]], out: str) -> None:
    """The run with a camera blinked the device's sync LED and wrote its edges beside the CSV,
    on the CSV's own time axis: at every telemetry row the level the edges imply is the one the
    row's SYNC_LED flag reports (two ways the device tells its output, checked against each
    other)."""
    m = re.search(r"sync output: (\d+) edges \(0 lost\) in (\S+)", out)
    assert m and Path(m[2]) == run.with_suffix(".sync.csv"), out
    with Path(m[2]).open() as fh:
        edges = [(float(r["t_s"]), r["lit"] == "1") for r in csv.DictReader(fh)]
    assert len(edges) == int(m[1]) + 1 and int(m[1]) >= 10  # 2 s of 50..177 ms intervals
    times = [t for t, _ in edges]
    checked = 0
    for r in rows:
        t = float(r["t_s"])
        if times[1] <= t < times[-1]:
            level = edges[bisect.bisect_right(times, t) - 1][1]
            assert bool(int(r["flags"]) & p.TelemetryFlag.SYNC_LED) == level, t
            checked += 1
    assert checked > 100


def test_udp_lines_are_parsed_strictly() -> None:
    assert parse_line('{"t": 1.5, "x": 0.1, "y": -0.2, "theta": 0.3}') == (1.5, 0.1, -0.2, 0.3)
    assert parse_line('{"x": 0.1, "y": 0}')[1:] == (0.1, 0.0, 0.0)  # type: ignore[index]
    for bad in ("", "nope", "[1, 2]", '{"x": 1}', '{"x": "a", "y": 0}', '{"x": NaN, "y": 0}'):
        assert parse_line(bad) is None, bad


def _sender(port: int, seconds: float, stop: threading.Event) -> threading.Thread:
    def send() -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            end = time.monotonic() + seconds
            k = 0
            while time.monotonic() < end and not stop.is_set():
                line = json.dumps({"t": k * 0.01, "x": 0.001 * k, "y": 0.0, "theta": 0.0})
                s.sendto((line + "\nnot json\n").encode(), ("127.0.0.1", port))
                k += 1
                time.sleep(0.01)

    t = threading.Thread(target=send, daemon=True)
    t.start()
    return t


def test_udp_source_binds_to_localhost_and_reads_poses() -> None:
    clock = time.monotonic
    src = UdpPoseSource(0, clock=clock).start()
    stop = threading.Event()
    try:
        assert src.sock.getsockname()[0] == "127.0.0.1"
        t = _sender(src.port, 0.5, stop)
        deadline = time.monotonic() + 5
        while src.received < 10 and time.monotonic() < deadline:
            time.sleep(0.02)
        pose = src(None)
        assert pose is not None and pose.x_m > 0 and src.bad_lines >= src.received - 1
    finally:
        stop.set()
        src.close()
    t.join(2)


def test_a_udp_source_that_goes_silent_stops_the_run() -> None:
    """Real time: poses for about a second, then nothing; the run ends with the reason."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # a free port (released for the command to take)
    stop = threading.Event()
    sender = _sender(port, 1.0, stop)
    code, _, err = invoke(
        "run",
        "--port",
        "sim://",
        "--profile",
        str(PROFILES / "forth.toml"),
        "--pose",
        f"udp:{port}",
        "--pose-lost",
        "0.3",
        "--no-progress",
    )
    stop.set()
    sender.join(2)
    assert code == 9, err
    assert err.count("\n") == 1 and f"udp:127.0.0.1:{port}: the body was lost" in err


def test_a_run_with_pose_columns_replays(tmp_path: Path) -> None:
    path = tmp_path / "run.csv"
    code, _, err = invoke(
        "run",
        "--port",
        "sim://?lockstep=1",
        "--profile",
        "w0=duty:-1@0.5s",
        "--pose",
        "camera:sim?size=320x240",
        "--csv",
        str(path),
        "--no-progress",
    )
    assert code == 0, err
    code, out, err = invoke("replay", str(path), "--save", str(tmp_path / "r.rrd"))
    assert code == 0 and "replayed" in out, err
