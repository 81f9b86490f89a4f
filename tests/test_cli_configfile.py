"""Defaults from the config file and the environment: command line > environment > file."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from eccbridge.cli import main

SIM = "sim://?lockstep=1"


def invoke(*args: str, env: dict[str, str] | None = None) -> tuple[int, str, str]:
    result = CliRunner().invoke(main, list(args), env=env)
    return result.exit_code, result.stdout, result.stderr


def _baud_seen(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Record the baud ``info`` opens the rig with (a URL ignores it, so look at the call)."""
    import eccbridge.cli.info as info

    seen: list[int] = []
    original = info.open_rig

    def spy(port: str, baud: int, *args: object, **kwargs: object) -> object:
        seen.append(baud)
        return original(port, baud, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(info, "open_rig", spy)
    return seen


def test_precedence_command_line_environment_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen = _baud_seen(monkeypatch)
    cfg = tmp_path / "c.toml"
    cfg.write_text("baud = 57600\n")
    assert invoke("--config", str(cfg), "info", SIM)[0] == 0
    assert invoke("--config", str(cfg), "info", SIM, env={"ECCBRIDGE_BAUD": "38400"})[0] == 0
    code, _, err = invoke(
        "--config", str(cfg), "info", SIM, "--baud", "9600", env={"ECCBRIDGE_BAUD": "38400"}
    )
    assert code == 0, err
    assert invoke("info", SIM)[0] == 0  # no file, no variable: the built-in default
    assert seen == [57600, 38400, 9600, 115200]


def test_default_path_and_the_environment_variable(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen = _baud_seen(monkeypatch)
    xdg = tmp_path / "xdg"
    (xdg / "eccbridge").mkdir(parents=True)
    (xdg / "eccbridge" / "config.toml").write_text("baud = 19200\n")
    other = tmp_path / "other.toml"
    other.write_text("baud = 4800\n")
    monkeypatch.setenv("XDG_CONFIG_HOME", str(xdg))
    assert invoke("info", SIM)[0] == 0
    assert invoke("info", SIM, env={"ECCBRIDGE_CONFIG": str(other)})[0] == 0
    assert seen == [19200, 4800]


def test_a_command_table_and_the_port(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        f'port = "{SIM}"\n[run]\nprofile = "w0=duty:-1@2rev"\nno-progress = true\n'
        "[goto]\ntolerance = 0.02\n"
    )
    code, out, err = invoke("--config", str(cfg), "run")
    assert code == 0, err
    assert "revolutions: w0 -2.0" in out and err == ""  # no progress bar: the file said so
    code, out, err = invoke("--config", str(cfg), "run", "--profile", "w0=duty:-1@1rev")
    assert code == 0 and "revolutions: w0 -1.0" in out
    code, out, err = invoke("--config", str(cfg), "run", "sim://?lockstep=1&mu=0.5")
    assert code == 0, err  # PORT on the command line wins over the file's port, no conflict


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("baud = \n", "Invalid value"),
        ("[run\n", "Expected ']'"),
        ("baudd = 9600\n", "baudd: not an option of any command"),
        ("[runn]\nrate = 5\n", "[runn] is not a command"),
        ("[run]\ntarget = 0.1\n", "[run] target: not an option of eccbridge run"),
        ("[run]\nrate = 'fast'\n", "[run] rate: 'fast' is not a valid integer"),
        ("baud = 0\n", "baud: 0 is not in the range"),
        ("[track.bogus]\ndpi = 100\n", "[track.bogus] is not a command"),
        ("[track]\ndpi = 50\n", "[track] dpi: 50 is not in the range"),
        (
            "[track.markers]\nrate = 5\n",
            "[track.markers] rate: not an option of eccbridge track markers",
        ),
    ],
)
def test_a_bad_file_is_one_line_exit_2(tmp_path: Path, text: str, needle: str) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    code, out, err = invoke("--config", str(cfg), "info", SIM)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith(f"eccbridge: error: config file {cfg}")
    assert needle in err


def test_a_subcommands_table(tmp_path: Path) -> None:
    """``[track.markers]`` for one subcommand; ``[track]`` for all of track's; deeper wins."""
    cfg = tmp_path / "c.toml"
    cfg.write_text("dpi = 90\n[track]\ndpi = 100\n")
    code, out, err = invoke(
        "--config", str(cfg), "track", "markers", "--out", str(tmp_path / "a.png")
    )
    assert code == 0 and "A4 at 100 dpi" in out, err
    cfg.write_text("[track]\ndpi = 100\n[track.markers]\ndpi = 80\n")
    code, out, err = invoke(
        "--config", str(cfg), "track", "markers", "--out", str(tmp_path / "b.png")
    )
    assert code == 0 and "A4 at 80 dpi" in out, err
    code, out, err = invoke(
        "--config", str(cfg), "track", "markers", "--out", str(tmp_path / "c.png"), "--dpi", "75"
    )
    assert code == 0 and "A4 at 75 dpi" in out, err


def test_a_key_of_another_command_is_fine(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text("tolerance = 0.02\n")  # goto's, at the top level: not info's, but no typo
    code, _, err = invoke("--config", str(cfg), "info", SIM)
    assert code == 0, err


def test_missing_explicit_file(tmp_path: Path) -> None:
    code, _, err = invoke("--config", str(tmp_path / "nope.toml"), "info", SIM)
    assert code == 2 and "does not exist" in err and err.count("\n") == 1
    code, _, err = invoke("info", SIM, env={"ECCBRIDGE_CONFIG": str(tmp_path / "nope.toml")})
    assert code == 2 and "does not exist" in err


def test_bad_environment_value_is_one_line() -> None:
    code, _, err = invoke("info", SIM, env={"ECCBRIDGE_BAUD": "fast"})
    assert code == 2 and err.count("\n") == 1 and "ECCBRIDGE_BAUD" in err
