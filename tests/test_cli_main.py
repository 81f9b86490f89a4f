"""The ``eccbridge`` group itself: -h/-V, one line for every usage error, -v/-q, completion."""

from __future__ import annotations

import logging
import subprocess
import sys
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from eccbridge import __version__
from eccbridge.cli import SUBCOMMANDS, main

ECCBRIDGE = str(Path(sys.executable).with_name("eccbridge"))


def invoke(*args: str, env: dict[str, str] | None = None) -> tuple[int, str, str]:
    result = CliRunner().invoke(main, list(args), env=env)
    return result.exit_code, result.stdout, result.stderr


@pytest.mark.parametrize("flag", ["-h", "--help"])
def test_help_flags(flag: str) -> None:
    code, out, err = invoke(flag)
    assert code == 0, err
    assert out.startswith("Usage: eccbridge") and "Commands:" in out
    assert "-V, --version" in out and "-h, --help" in out
    for name in SUBCOMMANDS:
        assert name in out


@pytest.mark.parametrize("flag", ["-V", "--version"])
def test_version_flags(flag: str) -> None:
    code, out, _ = invoke(flag)
    assert code == 0 and out == f"eccbridge {__version__}\n"


def test_subcommand_help_short_flag() -> None:
    code, out, _ = invoke("run", "-h")
    assert code == 0 and out.startswith("Usage: eccbridge run")


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["bogus"], "no such command 'bogus'"),
        (["--bogus"], "no such option '--bogus'"),
        (["-x", "info"], "no such option '-x'"),
        (["run", "--bogus"], "no such option '--bogus'"),
    ],
)
def test_usage_errors_are_one_line_exit_2(args: list[str], needle: str) -> None:
    code, out, err = invoke(*args)
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("eccbridge: error: ")
    assert needle in err.lower()


def test_bare_command_prints_help() -> None:
    code, out, _ = invoke()
    assert code == 0 and "Commands:" in out


def test_unknown_command_from_a_real_process() -> None:
    """The installed entry point, not only the in-process runner."""
    proc = subprocess.run([ECCBRIDGE, "bogus"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.startswith("eccbridge: error: ") and proc.stderr.count("\n") == 1


def _log_probe(*args: str) -> str:
    """Run ``ports`` with -v/-q and a warning/info/debug logged by the library meanwhile."""
    from serial.tools import list_ports

    original = list_ports.comports

    def noisy() -> list[object]:
        log = logging.getLogger("eccbridge.test")
        log.warning("probe warning")
        log.info("probe info")
        log.debug("probe debug")
        logging.getLogger("sim_backend.test").warning("probe sim warning")
        return []

    list_ports.comports = noisy
    try:
        code, _, err = invoke(*args)
    finally:
        list_ports.comports = original
    assert code == 0, err
    return err


def test_verbosity_levels() -> None:
    err = _log_probe("ports")
    assert "eccbridge: warning: probe warning\n" in err
    assert "eccbridge: warning: probe sim warning\n" in err
    assert "probe info" not in err and "probe debug" not in err
    err = _log_probe("ports", "-v")
    assert "eccbridge: probe info\n" in err and "probe debug" not in err
    for args in (("ports", "-vv"), ("-v", "ports", "-v")):  # either side of the command counts
        err = _log_probe(*args)
        assert "eccbridge: debug: eccbridge.test: probe debug" in err
    for args in (("ports", "-q"), ("-q", "ports")):
        err = _log_probe(*args)
        assert "probe" not in err


def test_every_command_takes_verbose_and_quiet() -> None:
    """Every command, and every subcommand of a command with subcommands (``track``)."""
    todo: list[tuple[str, click.Command | None]] = [
        (name, main.get_command(None, name))  # type: ignore[arg-type]
        for name in SUBCOMMANDS
    ]
    while todo:
        name, command = todo.pop()
        assert command is not None, name
        opts = {o for p in command.params for o in getattr(p, "opts", [])}
        assert {"-v", "--verbose", "-q", "--quiet"} <= opts, name
        if isinstance(command, click.Group):
            todo += [(f"{name} {n}", c) for n, c in command.commands.items()]


def test_a_command_group_like_the_program() -> None:
    """``track``: -v/-q before its subcommand, -h, and bare it shows its help (exit 0)."""
    code, out, err = invoke("track", "-v", "markers", "-h")
    assert code == 0 and out.startswith("Usage: eccbridge track markers"), err
    code, out, err = invoke("-q", "track", "-q", "markers", "-q", "--bogus")
    assert code == 2 and err.count("\n") == 1 and "no such option '--bogus'" in err.lower()
    code, out, _ = invoke("track")
    assert code == 0 and out.startswith("Usage: eccbridge track") and "calibrate" in out


def test_shell_completion() -> None:
    """click's completion works through the lazy group (commands and their options)."""

    def complete(**env: str) -> str:
        result = CliRunner().invoke(main, [], env=env, prog_name="eccbridge")
        assert result.exit_code == 0, result.output
        return result.stdout

    assert "_eccbridge_completion" in complete(_ECCBRIDGE_COMPLETE="bash_source")
    out = complete(_ECCBRIDGE_COMPLETE="bash_complete", COMP_WORDS="eccbridge ru", COMP_CWORD="1")
    assert "plain,run" in out.splitlines()
    out = complete(
        _ECCBRIDGE_COMPLETE="bash_complete", COMP_WORDS="eccbridge run --pro", COMP_CWORD="2"
    )
    assert "plain,--profile" in out.splitlines()
