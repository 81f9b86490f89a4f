"""``--save FILE.rrd``: recordings read back and compared with the CSV of the same run.

Runs on the lockstep ``sim://`` URL in-process (click's CliRunner), so device time is exact and
the tests are fast; the recording is read back with ``rr.chunk.RrdReader`` as a viewer would.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
import rerun_readback as rb
from cli_process import free_port, running_viewer
from click.testing import CliRunner

from eccbridge import protocol as p
from eccbridge.cli import main
from eccbridge.recording import rerun_logger as rl
from eccbridge.recording import rig_drawing as rd
from eccbridge.rig import Sample

SIM = "sim://?lockstep=1"
PROFILE = "w0=duty:-1@4rev;w1=speed:8@1.5s"


@pytest.fixture(autouse=True)
def strict() -> Iterator[None]:
    """Rerun's errors are warnings by default: make them fail the test."""
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(False)


def invoke(*args: str, env: dict[str, str | None] | None = None) -> tuple[int, str, str]:
    result = CliRunner().invoke(main, list(args), env=env)
    return result.exit_code, result.stdout, result.stderr


@pytest.fixture(scope="module")
def run_files(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """One ``eccbridge run`` at 500 Hz telemetry with ground truth: CSV and recording."""
    rr.set_strict_mode(True)
    d = tmp_path_factory.mktemp("run")
    csv_path, rrd = d / "run.csv", d / "run.rrd"
    port = SIM + "&baud=1000000"
    code, out, err = invoke(
        "run", "--port", port, "--profile", PROFILE, "--rate", "500",
        "--csv", str(csv_path), "--save", str(rrd), "--no-progress",
    )  # fmt: skip
    assert code == 0, err
    assert f"recording: {rrd}" in out  # the summary says where the recording went
    return csv_path, rrd


def _at(series: rb.Series, t_s: np.ndarray) -> np.ndarray:
    """The series' values at the CSV's device times (each must be there exactly once)."""
    t_ns = np.round(t_s * 1e9).astype(np.int64)
    idx = np.searchsorted(series.t_ns, t_ns - 1000)
    assert np.all(idx < series.t_ns.size)
    assert np.all(np.abs(series.t_ns[idx] - t_ns) <= 1000), "a CSV time is missing"
    return series.array()[idx]


def test_normal_end_verifies(run_files: tuple[Path, Path]) -> None:
    _, rrd = run_files
    res = rb.verify(rrd)
    assert res.returncode == 0, res.stderr


def test_recording_matches_the_csv_sample_for_sample(run_files: tuple[Path, Path]) -> None:
    csv_path, rrd = run_files
    c = rb.read_csv(csv_path)
    s = rb.read(rrd)
    n = c["t_s"].size
    assert n > 500  # 500 Hz for > 1.5 s
    for entity in ("telemetry/speed/w0", "telemetry/encoder", "truth/displacement"):
        assert s[f"/{entity}"].t_ns.size == n, entity  # every sample once, none dropped
    w0 = _at(s["/telemetry/speed/w0"], c["t_s"])
    np.testing.assert_allclose(w0[:, 0], c["w0_rad_s"], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(w0[:, 1], c["sp0_rad_s"], rtol=1e-5, atol=1e-6)
    w1 = _at(s["/telemetry/speed/w1"], c["t_s"])
    np.testing.assert_allclose(w1[:, 0], c["w1_rad_s"], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(w1[:, 1], c["sp1_rad_s"], rtol=1e-5, atol=1e-6)
    assert np.any(w1[:, 1] == 8.0)  # the speed setpoint is there
    enc = _at(s["/telemetry/encoder"], c["t_s"])
    np.testing.assert_array_equal(enc, np.column_stack((c["enc0"], c["enc1"])))
    assert enc[-1, 0] < -3 * 1920  # w0 turned 4 rev backwards
    angle = _at(s["/telemetry/angle"], c["t_s"])
    np.testing.assert_allclose(angle[:, 0], c["enc0"] * 2 * math.pi / 1920)
    duty = _at(s["/telemetry/duty"], c["t_s"])
    np.testing.assert_allclose(duty, np.column_stack((c["duty0"], c["duty1"])), atol=1e-5)
    flags = _at(s["/telemetry/flags"], c["t_s"])
    running = (c["flags"].astype(int) & 4) != 0  # PROFILE_RUNNING
    np.testing.assert_array_equal(flags[:, rl.FLAG_NAMES.index("profile_running")], running)
    mode = _at(s["/telemetry/mode"], c["t_s"])
    np.testing.assert_array_equal(mode, np.column_stack((c["mode0"], c["mode1"])))
    disp = _at(s["/truth/displacement"], c["t_s"])
    np.testing.assert_allclose(disp[:, 0], c["x_m"] - c["x_m"][0], atol=2e-6)
    assert disp[-1, 0] > 0.03  # negative duty moves the case towards +x
    force = _at(s["/truth/force"], c["t_s"])
    assert np.all(force[:, 0] > 5.0)  # the normal force carries the case's weight


def test_drawing_is_the_rig_at_its_true_angles(run_files: tuple[Path, Path]) -> None:
    _, rrd = run_files
    points = rb.read(rrd, "Points2D:positions")["/rig/body"]  # 4 feet, then the 2 masses
    feet = rb.Series(points.t_ns, [v[:4] for v in points.values])
    masses = rb.Series(points.t_ns, [v[4:] for v in points.values])
    strips = rb.read(rrd, "LineStrips2D:strips")["/rig/body"]  # case, 2 dials, 2 rods
    assert all(len(v) == 5 for v in strips.values)
    np.testing.assert_allclose(np.array(strips.values[-1][4])[1], masses.values[-1][1])
    truth = rb.read(rrd)
    duration_s = (feet.t_ns[-1] - feet.t_ns[0]) / 1e9
    assert 25 <= (feet.t_ns.size - 1) / duration_s <= 31  # ~30 frames a second of device time
    for k in range(0, feet.t_ns.size, 7):
        f = np.array(feet.values[k])
        assert f.shape == (4, 2)
        assert math.dist(f[0], f[1]) == pytest.approx(rd.FEET_LONGITUDINAL_M, abs=1e-6)
        assert math.dist(f[1], f[2]) == pytest.approx(rd.FEET_TRANSVERSAL_M, abs=1e-6)
    phis, disp = truth["/truth/angle"], truth["/truth/displacement"]
    heading = truth["/truth/heading"]
    start = None
    turned = 0.0
    for k in range(0, masses.t_ns.size, 5):
        i = int(np.searchsorted(phis.t_ns, masses.t_ns[k]))
        assert phis.t_ns[i] == masses.t_ns[k] == heading.t_ns[i] == disp.t_ns[i]
        (dx, dy), theta = disp.values[i][:2], heading.values[i][0]
        turned = max(turned, abs(theta))
        m = np.array(masses.values[k])
        for wheel, phi in enumerate(phis.values[i]):
            # each mass on its dial at the wheel's true angle, the dial turned with the case
            # (heading) and moved with it; screen y is down: a mass hanging at phi = 0 of an
            # unturned case is drawn below its axle (+y on screen)
            local = rd.eccentric_rod_local(wheel, phi)[1:]
            plane = rd.Pose2D(dx, dy, theta).apply(local)[0]
            off = m[wheel] - np.array([plane[0], -plane[1]])
            if start is None:
                start = off  # the body's position at the start (the series are relative)
            np.testing.assert_allclose(off, start, atol=1e-5)
    assert turned > 0.01  # wheel 1 turned the case (the planar body): the dials turned with it
    trail = rb.read(rrd, "LineStrips2D:strips")["/rig/trail"]
    last = np.array(trail.values[-1][0])  # one strip a row
    assert last[-1, 0] - last[0, 0] > 0.03  # the trail follows the body towards +x


def test_metadata_styles_and_blueprint_are_in_the_file(run_files: tuple[Path, Path]) -> None:
    _, rrd = run_files
    st = rb.statics(rrd)
    text = st["/meta"]["TextDocument:text"][0][0]
    for key in (
        "| firmware | ", f"| protocol | {p.PROTOCOL_VERSION} (schema 0x", "| port | sim://",
        "| profile | inline (",
        "rate 500 Hz", "| counts_per_rev | 1920 |",
    ):  # fmt: skip
        assert key in text, key
    assert st["/telemetry/speed/w0"]["SeriesLines:names"] == [["w0", "sp0"]]
    bp_text = rb.blueprint_text(rrd)
    assert "wheel speed (rad/s)" in bp_text and "rig (top view" in bp_text


def test_simulate_saves_its_trajectory(tmp_path: Path) -> None:
    csv_path, rrd = tmp_path / "s.csv", tmp_path / "s.rrd"
    code, _, err = invoke(
        "simulate", "--duration", "1", "--rate", "200", "--csv", str(csv_path), "--save", str(rrd)
    )
    assert code == 0, err
    assert rb.verify(rrd).returncode == 0
    c = rb.read_csv(csv_path)
    s = rb.read(rrd)
    phi = _at(s["/truth/angle"], c["t_s"])
    np.testing.assert_allclose(phi[:, 0], c["phi_rad"], rtol=1e-12)
    force = _at(s["/truth/force"], c["t_s"])
    np.testing.assert_allclose(force, np.column_stack((c["N_n"], c["F_n"])), rtol=1e-12)
    x = _at(s["/truth/displacement"], c["t_s"])
    np.testing.assert_allclose(x[:, 0], c["x_m"] - c["x_m"][0], atol=1e-15)
    points = rb.read(rrd, "Points2D:positions")["/rig/body"]
    assert all(len(v) == 5 for v in points.values)  # the line model has one eccentric


def test_goto_saves_a_recording(tmp_path: Path) -> None:
    rrd = tmp_path / "g.rrd"
    code, _, err = invoke(
        "goto", "--port", "sim://?lockstep=1", "--target", "0.02",
        "--tolerance", "0.005", "--save", str(rrd), "--no-progress",
    )  # fmt: skip
    assert code == 0, err
    assert rb.verify(rrd).returncode == 0
    assert "goto +0.0200 m" in rb.statics(rrd)["/meta"]["TextDocument:text"][0][0]
    disp = rb.read(rrd)["/truth/displacement"].array()
    assert disp[-1, 0] == pytest.approx(0.02, abs=0.005)  # the recording saw the body arrive


def test_viewer_without_display_warns_and_still_saves(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(rl, "VIEWER_PORT", 1)  # nothing listens there: no viewer to reach
    rrd = tmp_path / "v.rrd"
    env: dict[str, str | None] = {"DISPLAY": None, "WAYLAND_DISPLAY": None}
    code, _, err = invoke(
        "run", "--port", SIM, "--profile", "w0=duty:-1@1rev", "--no-progress",
        "--viewer", "--save", str(rrd), env=env,
    )  # fmt: skip
    assert code == 0, err
    assert err.count("eccbridge: warning: --viewer: no display") == 1
    assert rb.verify(rrd).returncode == 0
    code, out, err = invoke(
        "run", "--port", SIM, "--profile", "w0=duty:-1@1rev", "--no-progress", "--viewer", env=env
    )
    assert code == 0 and "revolutions" in out and "no live view" in err


def test_unwritable_save_is_a_usage_error(tmp_path: Path) -> None:
    code, _, err = invoke(
        "run", "--port", SIM, "--profile", "w0=duty:-1@1rev", "--no-progress",
        "--save", str(tmp_path / "no" / "such" / "dir.rrd"),
    )  # fmt: skip
    assert code == 2 and err.startswith("eccbridge: error: cannot write") and err.count("\n") == 1


# --------------------------------------------------------------------------- pure geometry


def test_drawing_geometry() -> None:
    frame = rd.draw(rd.Pose2D(0.1, -0.02, math.pi / 2), (0.0, math.pi / 2))
    f = frame.feet
    assert math.dist(f[0], f[1]) == pytest.approx(0.131)
    assert math.dist(f[1], f[2]) == pytest.approx(0.113)
    assert np.allclose(frame.case[0], frame.case[-1])  # closed outline
    assert np.allclose(f.mean(axis=0), [0.1, -0.02])
    # Heading 90 deg: the case frame's -y (phi0 = 0, hanging) is the plane's +x.
    rod0 = frame.rods[0]
    assert np.allclose(rod0[1] - rod0[0], [rd.ECCENTRIC_RADIUS_M, 0.0])
    # phi1 = 90 deg: the mass points along the case's +x, here the plane's +y.
    rod1 = frame.rods[1]
    assert np.allclose(rod1[1] - rod1[0], [0.0, rd.ECCENTRIC_RADIUS_M])
    assert len(rd.draw(rd.Pose2D(), (1.0, None)).rods) == 1


def test_trail_is_decimated_and_bounded() -> None:
    trail = rd.Trail(spacing_m=0.001, max_points=100)
    kept = [trail.add(i * 1e-4, 0.0) for i in range(10_000)]  # 1 m in 0.1 mm steps
    assert sum(kept) < 1000
    pts = trail.array()
    assert len(pts) <= 101 and pts[0, 0] == 0.0 and pts[-1, 0] > 0.99
    assert not trail.add(math.nan, 0.0)


def test_frame_times_hold_the_rate_across_batches() -> None:
    t = np.arange(0, 2.0, 0.001)
    first = rd.frame_times(t[:1000], -math.inf, 30.0)
    second = rd.frame_times(t[1000:], float(t[first[-1]]), 30.0)
    times = np.concatenate((t[first], t[1000:][second]))
    assert np.all(np.diff(times) >= 1 / 30 - 1e-9)
    assert 59 <= times.size <= 61


def test_viewer_and_save_at_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A running viewer is reached (here a headless gRPC proxy), and the file is still written."""
    port = free_port()
    with running_viewer(port):
        monkeypatch.setattr(rl, "VIEWER_PORT", port)
        rrd = tmp_path / "both.rrd"
        code, _, err = invoke(
            "run", "--port", SIM, "--profile", "w0=duty:-1@1rev", "--no-progress",
            "--viewer", "--save", str(rrd),
        )  # fmt: skip
    assert code == 0 and err == "", err  # no warning: the viewer was reached
    assert rb.verify(rrd).returncode == 0
    assert rb.read(rrd)["/telemetry/encoder"].t_ns.size > 10


def test_a_failing_recording_is_a_warning_not_the_commands_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(self: rl.ColumnLogger, cols: object) -> None:
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(rl.ColumnLogger, "log_run", broken)
    rrd = tmp_path / "f.rrd"
    code, out, err = invoke(
        "run", "--port", SIM, "--profile", "w0=duty:-1@1rev", "--no-progress", "--save", str(rrd)
    )
    assert code == 0 and "revolutions: w0 -1.0" in out
    assert err == "eccbridge: warning: the Rerun recording may be incomplete: disk on fire\n"
    assert rb.verify(rrd).returncode == 0  # still closed properly: metadata only


def test_the_hand_off_never_blocks_and_counts_what_it_drops(tmp_path: Path) -> None:
    rec = rl.open_stream(tmp_path / "h.rrd", False)
    assert rec is not None
    logger = rl.RerunLogger(rec, max_pending=3)
    logger.close()
    logger.close()  # idempotent
    tel = p.Telemetry(0, 0, 0, 0, 0.0, 0.0, 0.0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    for _ in range(5):
        logger(Sample(0.0, 0, tel))  # after close: dropped, counted, never raised
    assert logger.dropped == 5 and logger.error is None
    assert rb.verify(tmp_path / "h.rrd").returncode == 0
