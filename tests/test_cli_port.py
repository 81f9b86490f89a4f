"""Every rig command takes the port both ways, ``PORT`` or ``--port PORT``, with the same rules."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from eccbridge.cli import main

SIM = "sim://?lockstep=1"
# command -> the arguments it needs besides the port (kept short: lockstep, a fraction of a second)
RIG_COMMANDS = {
    "info": [],
    "stop": [],
    "config": ["get"],
    "run": ["--profile", "w0=duty:-1@0.2s", "--no-progress"],
    "goto": ["--target", "0.001", "--tolerance", "0.05", "--timeout", "5", "--no-progress"],
}


def invoke(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(main, list(args))
    return result.exit_code, result.stdout, result.stderr


@pytest.mark.parametrize("name", sorted(RIG_COMMANDS))
def test_both_forms_work(name: str) -> None:
    extra = RIG_COMMANDS[name]
    code_a, out_a, err_a = invoke(name, SIM, *extra)
    assert code_a == 0, err_a
    code_b, out_b, err_b = invoke(name, "--port", SIM, *extra)
    assert code_b == 0, err_b
    assert out_a.splitlines()[0] == out_b.splitlines()[0]


@pytest.mark.parametrize("name", sorted(RIG_COMMANDS))
def test_missing_or_twice_is_one_line(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    extra = RIG_COMMANDS[name]
    from serial.tools import list_ports

    monkeypatch.setattr(list_ports, "comports", lambda: [])  # no board plugged in
    code, _, err = invoke(name, *extra)  # neither form: ECCBRIDGE_PORT, else the one board
    assert code == 3 and err.count("\n") == 1
    assert err.startswith("eccbridge: error: --port auto: no board found"), err
    monkeypatch.setenv("ECCBRIDGE_PORT", SIM)
    code, _, err = invoke(name, *extra)
    assert code == 0, err
    code, _, err = invoke(name, SIM, "--port", "sim://?lockstep=1&mu=0.5", *extra)
    assert code == 2 and err.count("\n") == 1 and "the port twice" in err
    code, _, err = invoke(name, SIM, "--port", SIM, *extra)  # the same port twice is fine
    assert code == 0, err


def test_help_shows_both_forms() -> None:
    for name in RIG_COMMANDS:
        code, out, _ = invoke(name, "--help")
        assert code == 0
        assert f"eccbridge {name} [OPTIONS] [PORT]" in out and "--port PORT" in out
