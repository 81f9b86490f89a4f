"""What a wheel carries: the example profiles by name and the firmware, built and flashed by CLI."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from eccbridge import firmware, profiles, resources
from eccbridge.cli import main
from eccbridge.errors import UsageError

ROOT = Path(__file__).resolve().parents[1]


def test_profiles_load_by_name_and_a_file_wins(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    names = resources.profile_names()
    assert {"forth", "back", "rotate"} <= set(names)
    forth = profiles.load("forth")
    assert forth == profiles.load(str(ROOT / "examples" / "profiles" / "forth.toml"))
    assert profiles.load("forth.toml") == forth
    with pytest.raises(UsageError, match=r"no bundled profile of that name \(.*forth.*\)"):
        profiles.load("fourth")
    # A file in the working directory shadows the bundled profile of the same name.
    mine = '[[w0]]\nkind = "constant"\ndrive = "duty"\nvalue = 0.5\nduration_s = 1.0\n'
    (tmp_path / "forth").write_text('name = "mine"\n' + mine)
    monkeypatch.chdir(tmp_path)
    assert profiles.load("forth").name == "mine"


def test_the_build_hook_ships_profiles_and_firmware(tmp_path: Path) -> None:
    """setup.py's build_py copies what resources.py looks for into the built package."""
    subprocess.run(
        [sys.executable, "setup.py", "-q", "build_py", "--build-lib", str(tmp_path)],
        cwd=ROOT,
        check=True,
        capture_output=True,
    )
    data = tmp_path / "eccbridge" / "_data"
    assert {p.name for p in (data / "profiles").glob("*.toml")} >= {"forth.toml", "rotate.toml"}
    sketch = data / "firmware" / "arduino" / "eccbridge"
    assert (sketch / "eccbridge.ino").is_file() and (sketch.parent / "Makefile").is_file()
    shipped = {p.name for p in sketch.iterdir()}
    source = {
        p.name
        for p in (ROOT / "firmware" / "arduino" / "eccbridge").iterdir()
        if p.suffix in (".ino", ".cpp", ".h")
    }
    assert shipped == source


def test_firmware_board_and_toolchain_are_checked() -> None:
    with pytest.raises(UsageError, match="board must be one of uno, mega"):
        firmware.check_board("nano")
    with pytest.raises(UsageError, match="toolchain must be"):
        firmware.build("uno", toolchain="platformio")


def test_firmware_build_path_and_upload_dry_run(monkeypatch: pytest.MonkeyPatch) -> None:
    from toolcheck import require_tool

    for tool in firmware.OFFLINE_TOOLS:
        require_tool(tool)
    runner = CliRunner()
    result = runner.invoke(main, ["firmware", "build", "--toolchain", "offline"])
    assert result.exit_code == 0, result.output
    elf = Path(result.stdout.splitlines()[0].removeprefix("elf "))
    assert elf.is_file() and elf.suffix == ".elf"
    assert "flash" in result.stderr and "budget" in result.stderr
    # Same sources, same options: the same cached build.
    path = runner.invoke(main, ["firmware", "path"])
    assert path.exit_code == 0 and Path(path.stdout.strip()) == elf
    dry = runner.invoke(main, ["firmware", "upload", "--port", "/dev/ttyACM9", "--dry-run"])
    assert dry.exit_code == 0, dry.output
    cmd = dry.stdout.split()
    assert cmd[:7] == ["avrdude", "-p", "atmega328p", "-c", "arduino", "-P", "/dev/ttyACM9"]
    assert cmd[-1] == f"flash:w:{elf.with_suffix('.hex')}:i"


def test_a_bad_firmware_option_is_one_line() -> None:
    result = CliRunner().invoke(main, ["firmware", "build", "--board", "nano"])
    assert result.exit_code == 2
    assert result.stderr.count("\n") == 1 and result.stderr.startswith("eccbridge: error:")
