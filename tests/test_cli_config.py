"""``eccbridge config PORT get|set|reset|export|import`` on simulated rigs that keep an EEPROM file.

A simulated board's EEPROM in a file (``sim://?eeprom=PATH``) outlives the port: what one
command stores the next one finds, on the virtual device and on the firmware in simavr, and the
two read each other's file (one layout, docs/firmware.md).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from eccbridge.cli import main

sys.path.insert(0, str(Path(__file__).parent / "conformance"))
from backends import firmware_elf


def config(port: str, *args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(main, ["config", port, *args])
    return result.exit_code, result.stdout, result.stderr


def url(eeprom: Path, extra: str = "") -> str:
    return f"sim://?lockstep=1&eeprom={eeprom}{extra}"


def values(out: str) -> dict[str, str]:
    rows = [line.split(" = ", 1) for line in out.splitlines() if " = " in line]
    return {k.strip(): v for k, v in rows}


def test_get_set_and_keep_between_runs(tmp_path: Path) -> None:
    eeprom = tmp_path / "rig.eeprom"
    code, out, _ = config(url(eeprom), "get")
    assert code == 0 and "none stored" in out.splitlines()[0]
    assert values(out)["counts_per_rev"] == "1920" and values(out)["name"] == ""
    code, out, _ = config(url(eeprom), "set", "kp0=0.15", "name=bench rig", "enc1_reverse=true")
    assert code == 0 and "3 setting(s) set" in out
    assert eeprom.stat().st_size == 1024
    code, out, _ = config(url(eeprom), "get")  # a new port, a new device: the file's settings
    assert code == 0 and "stored" in out.splitlines()[0]
    got = values(out)
    assert (got["kp0"], got["name"], got["enc1_reverse"]) == ("0.15", "bench rig", "true")
    code, out, _ = config(url(eeprom), "get", "kp0")
    assert (code, out) == (0, "0.15\n")
    code, out, _ = config(url(eeprom), "get", "--json")
    doc = json.loads(out)
    assert doc["status"] == "stored" and doc["settings"]["kp0"] == 0.15
    assert doc["settings"]["enc1_reverse"] is True and doc["settings"]["counts_per_rev"] == 1920


def test_export_import_and_reset(tmp_path: Path) -> None:
    eeprom = tmp_path / "rig.eeprom"
    assert config(url(eeprom), "set", "watchdog_ms=800", "kff1=0.04")[0] == 0
    export = tmp_path / "rig.toml"
    code, out, _ = config(url(eeprom), "export", str(export))
    assert code == 0 and export.is_file()
    text = export.read_text()
    assert "watchdog_ms = 800" in text and "kff1 = 0.04" in text
    assert config(url(eeprom), "reset")[0] == 0
    assert values(config(url(eeprom), "get")[1])["watchdog_ms"] == "500"
    code, out, _ = config(url(eeprom), "import", str(export))
    assert code == 0
    assert values(config(url(eeprom), "get")[1])["watchdog_ms"] == "800"
    code, out, _ = config(url(eeprom), "export", "-")
    assert code == 0 and out.startswith("# eccbridge settings of") and "kff1 = 0.04" in out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["set", "watchdog_ms=20"], "watchdog_ms must be 50..10000, not 20"),
        (["set", "kp0=-1"], "setting kp0: a finite number >= 0"),
        (["set", "enc0_reverse=maybe"], "enc0_reverse: 0/1 or true/false"),
        (["set", "cpr=1000"], "unknown setting 'cpr'"),
        (["set", "name=" + "x" * 13], "up to 12 printable ASCII characters"),
        (["set", "kp0"], "set wants NAME=VALUE"),
        (["set"], "set needs NAME=VALUE"),
        (["get", "nosuch"], "unknown setting 'nosuch'"),
        (["import", "/nonexistent/rig.toml"], "cannot read /nonexistent/rig.toml"),
        (["frob"], "Invalid value for 'ACTION'"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, args: list[str], message: str) -> None:
    code, out, err = config(url(tmp_path / "e"), *args)
    assert code == 2, (out, err)
    assert err.startswith("eccbridge: error: ") and message in err and err.count("\n") == 1


def test_import_refuses_an_unknown_or_broken_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("kp0 = 0.1\nspeed = 3\n")
    code, _, err = config(url(tmp_path / "e"), "import", str(bad))
    assert code == 2 and "unknown setting 'speed'" in err
    bad.write_text("kp0 = [")
    code, _, err = config(url(tmp_path / "e"), "import", str(bad))
    assert code == 2 and "not a settings file" in err


def test_firmware_in_simavr_keeps_its_eeprom_and_shares_the_layout(tmp_path: Path) -> None:
    elf = firmware_elf()
    eeprom = tmp_path / "uno.eeprom"
    firmware = f"&firmware={elf}"
    code, out, _ = config(url(eeprom, firmware), "set", "counts_per_rev=1200", "name=uno")
    assert code == 0, out
    code, out, _ = config(url(eeprom, firmware), "get")
    assert code == 0 and "stored" in out.splitlines()[0]
    assert (values(out)["counts_per_rev"], values(out)["name"]) == ("1200", "uno")
    # The virtual device reads the file the firmware wrote.
    code, out, _ = config(url(eeprom), "get", "counts_per_rev")
    assert (code, out) == (0, "1200\n")
