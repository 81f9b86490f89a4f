"""``eccbridge info/stop/ports/run`` in-process on the lockstep ``sim://`` URL."""

from __future__ import annotations

import csv
from pathlib import Path

from click.testing import CliRunner

from eccbridge import profiles
from eccbridge import protocol as p
from eccbridge.cli import main
from eccbridge.recording import BASE_COLUMNS, TRUTH_COLUMNS

SIM = "sim://?lockstep=1"


def invoke(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(main, list(args))
    return result.exit_code, result.stdout, result.stderr


def test_info_prints_the_handshake() -> None:
    code, out, _ = invoke("info", SIM)
    assert code == 0
    assert "board: virtual" in out
    assert f"protocol: {p.PROTOCOL_VERSION} (schema 0x{p.SCHEMA_HASH:08X})" in out


def test_stop_reports_success() -> None:
    code, out, _ = invoke("stop", SIM, "--estop")
    assert code == 0 and "wheels stopped, emergency stop latched" in out


def test_ports_lists_or_says_none() -> None:
    code, out, err = invoke("ports")
    assert code == 0
    assert out or "no serial ports found" in err


def test_run_writes_csv_and_summary(tmp_path: Path) -> None:
    path = tmp_path / "run.csv"
    code, out, err = invoke(
        "run", "--port", SIM, "--profile", "w0=duty:-1@3rev", "--csv", str(path), "--no-progress"
    )
    assert code == 0, err
    assert "revolutions: w0 -3.0" in out
    assert "displacement: x +" in out  # negative duty moves the case towards +x
    assert "telemetry lost 0" in out
    with path.open() as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == BASE_COLUMNS + TRUTH_COLUMNS
    assert f"csv: {path} ({len(rows)} rows)" in out
    seqs = [int(r["seq"]) for r in rows]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    assert min(float(r["duty0"]) for r in rows) == -1.0


def test_run_duration_cuts_the_profile(tmp_path: Path) -> None:
    code, out, _ = invoke("run", "--port", SIM, "--profile", "w0=speed:10@20s", "--duration", "1")
    assert code == 0
    seconds = float(out.split("duration: ")[1].split(" s")[0])
    assert 0.8 < seconds < 1.3


def test_failures_are_one_line_with_their_exit_code(tmp_path: Path) -> None:
    code, _, err = invoke("run", "--port", SIM, "--profile", "w0=speed:99@1s")
    assert code == 2 and err.count("\n") == 1 and "over the motor's limit" in err
    code, _, err = invoke("info", "/dev/nonexistent-eccbridge", "--reset-wait", "0")
    assert code == 3 and err.startswith("eccbridge: error: cannot open /dev/nonexistent")
    code, _, err = invoke("info", "sim://?bogus=1")
    assert code == 2 and "unknown simulator option 'bogus'" in err
    unplug = "sim://?lockstep=1&disconnect_after_s=1"
    out_csv = str(tmp_path / "x.csv")
    code, _, err = invoke("run", "--port", unplug, "--profile", "w0=duty:0.5@5s", "--csv", out_csv)
    assert code == 3 and "lost sim://" in err and "Traceback" not in err
    rows = (tmp_path / "x.csv").read_text().splitlines()
    assert len(rows) > 10


def test_unwritable_csv_is_one_line_exit_2(tmp_path: Path) -> None:
    bad = str(tmp_path / "no" / "such" / "dir.csv")
    for args in (
        ("run", "--port", SIM, "--profile", "w0=duty:0.5@1s", "--csv", bad, "--no-progress"),
        ("goto", "--port", SIM, "--target", "0.01", "--csv", bad, "--no-progress"),
    ):
        code, _, err = invoke(*args)
        assert code == 2, (args, err)
        assert err.startswith(f"eccbridge: error: cannot write {bad}") and err.count("\n") == 1


def test_run_ends_non_zero_with_a_summary_line_when_the_model_stops(tmp_path: Path) -> None:
    # On main: exit 0 and a normal-looking summary; the only sign a bare stderr line.
    out = tmp_path / "stop.csv"
    result = CliRunner().invoke(
        main,
        ["run", "--port", "sim://?lockstep=1", "--profile", "w0=speed:13@3s;w1=speed:-13@3s",
         "--csv", str(out), "--no-progress"],
    )  # fmt: skip
    assert result.exit_code == 6, result.output
    assert "ended: sim://?lockstep=1: the simulated model stopped at device time" in result.stdout
    assert (
        result.stderr.strip()
        .splitlines()[-1]
        .startswith("eccbridge: error: sim://?lockstep=1: the simulated model stopped")
    )
    rows = out.read_text().splitlines()
    assert f"telemetry {len(rows) - 1} recorded" in result.stdout


def test_run_counts_the_telemetry_it_recorded_not_what_came_before() -> None:
    from eccbridge.cli.run import RunSummary
    from eccbridge.rig import Rig

    with Rig.open("sim://?lockstep=1") as rig:
        rig.set_telemetry(100)
        rig.sleep(0.5)  # telemetry before the run's listener (a reused port) ...
        summary = RunSummary()
        rig.add_listener(summary)
        rig.sleep(0.5)
        rig.remove_listener(summary)
        lines = summary.report(rig, profiles.parse_inline("w0=duty:0.5@1s")).lines
    assert rig.stats.telemetry > summary.rows + 20
    assert f"telemetry {summary.rows} recorded" in "\n".join(lines)
