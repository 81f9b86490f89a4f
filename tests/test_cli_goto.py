"""``eccbridge goto`` in-process on the lockstep ``sim://`` URL: summary, failures, safety."""

from __future__ import annotations

import csv
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

import eccbridge.cli.goto as cli_goto
import sim_backend.device.core as device_core
from eccbridge import control
from eccbridge import protocol as p
from eccbridge.cli import main
from eccbridge.control import LoopStats, Tick
from eccbridge.rig import Rig

SIM = "sim://?lockstep=1"


def invoke(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(main, ["goto", *args])
    return result.exit_code, result.stdout, result.stderr


def test_goto_summary_and_csv(tmp_path: Path) -> None:
    path = tmp_path / "goto.csv"
    code, out, err = invoke("--port", SIM + "&mu=0.52", "--target", "-0.05", "--csv", str(path))
    assert code == 0, err
    error_mm = float(out.split("error: ")[1].split(" mm")[0])
    assert abs(error_mm) <= 5.0
    for key in ("target: -0.0500 m", "reached: -0.0", "time: ", "revolutions: w0 +", "ticks: ",
                " missed", "jitter: mean "):  # fmt: skip
        assert key in out
    assert "goto -0.0500 m: t" in err  # progress on stderr
    with path.open() as f:
        rows = list(csv.DictReader(f))
    assert rows and "x_m" in rows[0] and float(rows[-1]["duty0"]) == 0.0


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--target", "abc"], "'abc' is not a valid float"),
        (["--target", "0.05", "--tolerance", "-0.01"], "tolerance must be > 0"),
        (["--target", "0.05", "--rate", "0"], "--rate must be in"),
        (["--target", "nan"], "finite"),
    ],
)
def test_bad_inputs_are_one_line_exit_2(args: list[str], needle: str) -> None:
    code, _, err = invoke("--port", SIM, *args)
    assert code == 2 and err.count("\n") == 1 and needle in err, err
    assert err.startswith("eccbridge: error: ")


def test_no_pose_source_is_one_line_exit_2(monkeypatch: pytest.MonkeyPatch) -> None:
    caps = device_core.CAPABILITIES & ~p.Capability.GROUND_TRUTH
    monkeypatch.setattr(device_core, "CAPABILITIES", caps)  # a device without ground truth
    code, _, err = invoke("--port", SIM, "--target", "0.05")
    assert code == 2 and err.count("\n") == 1 and "goto needs a position source" in err


def test_timeout_is_one_line_exit_7() -> None:
    code, _, err = invoke("--port", SIM, "--target", "0.5", "--timeout", "1", "--no-progress")
    assert code == 7 and err.count("\n") == 1 and "not reached within 1 s" in err


def recording_rig(monkeypatch: pytest.MonkeyPatch) -> list[Rig]:
    """Make the command open its rig through a port that keeps every frame the host sent."""
    rigs: list[Rig] = []

    def open_rig(port: str, *args: Any, **kwargs: Any) -> Rig:
        rig = Rig.open(port)
        rigs.append(rig)
        sent: list[p.Frame] = []
        decoder = p.StreamDecoder()
        inner = rig._write

        def write(data: bytes) -> None:
            sent.extend(decoder.feed(data))
            inner(data)

        rig._write = write  # type: ignore[method-assign]
        rig.sent = sent  # type: ignore[attr-defined]
        return rig

    monkeypatch.setattr(cli_goto, "open_rig", open_rig)
    return rigs


def motion_types(rig: Rig) -> list[p.MsgType]:
    moves = (p.MsgType.SET_DUTY, p.MsgType.STOP, p.MsgType.ESTOP)
    return [f.type for f in rig.sent if f.type in moves]  # type: ignore[attr-defined]


def test_ctrl_c_stops_the_wheels_exit_130(monkeypatch: pytest.MonkeyPatch) -> None:
    rigs = recording_rig(monkeypatch)
    real_goto = control.goto

    def goto(*args: Any, on_tick: Callable[[Tick, LoopStats], None], **kw: Any) -> Any:
        def interrupting(tick: Tick, stats: LoopStats) -> None:
            on_tick(tick, stats)
            if tick.t_s >= 1.5:  # the wheel turns by now
                raise KeyboardInterrupt

        return real_goto(*args, on_tick=interrupting, **kw)

    monkeypatch.setattr(cli_goto, "goto", goto)
    code, _, err = invoke("--port", SIM, "--target", "0.2", "--no-progress")
    assert code == 130 and err == "eccbridge: error: interrupted\n"
    types = motion_types(rigs[0])
    assert p.MsgType.SET_DUTY in types and types[-1] == p.MsgType.STOP


def test_pulled_cable_is_one_line_exit_3(tmp_path: Path) -> None:
    url = SIM + "&disconnect_after_s=1.5"
    code, _, err = invoke("--port", url, "--target", "0.2", "--no-progress")
    assert code == 3 and err.count("\n") == 1 and "lost sim://" in err
    assert "Traceback" not in err
