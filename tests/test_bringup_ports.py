"""Finding the board: USB ids, `--port auto`, $ECCBRIDGE_PORT, and the permission hint."""

from __future__ import annotations

import errno
import json
from types import SimpleNamespace
from typing import Any

import pytest
from click.testing import CliRunner

from eccbridge.cli import main
from eccbridge.errors import UsageError
from eccbridge.rig import discovery
from eccbridge.rig.errors import RigConnectionError


def info(device: str, vid: int | None = None, pid: int | None = None, **kw: Any) -> Any:
    return SimpleNamespace(
        device=device,
        vid=vid,
        pid=pid,
        serial_number=kw.get("serial"),
        description=kw.get("description", "n/a"),
    )


UNO = info("/dev/ttyACM0", 0x2341, 0x0043, serial="85734323", description="Arduino Uno")
CH340 = info("/dev/ttyUSB0", 0x1A86, 0x7523, description="USB Serial")
BLUETOOTH = info("/dev/ttyS0")
MODEM = info("/dev/ttyACM1", 0x1199, 0x9071, description="Sierra modem")


def test_likely_boards_are_classified_by_their_usb_ids() -> None:
    entries = discovery.list_ports([MODEM, CH340, UNO, BLUETOOTH])
    assert [e.device for e in entries] == [
        "/dev/ttyACM0",
        "/dev/ttyACM1",
        "/dev/ttyS0",
        "/dev/ttyUSB0",
    ]
    kinds = {e.device: e.board for e in entries}
    assert kinds["/dev/ttyACM0"] == "Arduino"
    assert kinds["/dev/ttyUSB0"].startswith("CH340")
    assert kinds["/dev/ttyACM1"] is None and kinds["/dev/ttyS0"] is None
    assert entries[0].vid_pid == "2341:0043" and entries[2].vid_pid == "-"
    assert entries[2].description == "-"


def test_auto_picks_the_one_board_and_names_the_candidates_otherwise() -> None:
    assert discovery.resolve_port("auto", [MODEM, UNO, BLUETOOTH]) == "/dev/ttyACM0"
    with pytest.raises(UsageError, match=r"2 boards found: /dev/ttyACM0 \(Arduino\), /dev/ttyUSB0"):
        discovery.resolve_port("auto", [UNO, CH340])
    with pytest.raises(RigConnectionError, match=r"no board found.*serial ports: /dev/ttyS0"):
        discovery.resolve_port("auto", [BLUETOOTH])
    assert discovery.resolve_port("sim://", []) == "sim://"


def test_the_environment_names_the_port_when_none_is_given(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(discovery.PORT_ENV, "/dev/ttyACM7")
    assert discovery.resolve_port(None, []) == "/dev/ttyACM7"
    assert discovery.resolve_port("/dev/ttyX", []) == "/dev/ttyX"
    monkeypatch.setenv(discovery.PORT_ENV, "auto")
    assert discovery.resolve_port(None, [UNO]) == "/dev/ttyACM0"
    monkeypatch.delenv(discovery.PORT_ENV)
    assert discovery.resolve_port(None, [CH340]) == "/dev/ttyUSB0"


def test_rig_commands_take_the_port_from_the_environment_or_auto(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from serial.tools import list_ports

    runner = CliRunner()
    monkeypatch.setenv(discovery.PORT_ENV, "sim://?lockstep=1")
    out = runner.invoke(main, ["info"])
    assert out.exit_code == 0 and "port: sim://?lockstep=1" in out.stdout, out.output
    monkeypatch.delenv(discovery.PORT_ENV)
    monkeypatch.setattr(list_ports, "comports", lambda: [BLUETOOTH])
    for args in (["stop"], ["check", "auto"], ["run", "--profile", "forth"]):
        out = runner.invoke(main, args)
        assert out.exit_code == 3, (args, out.output)
        assert "--port auto: no board found" in out.stderr and "/dev/ttyS0" in out.stderr


def test_permission_denied_says_what_to_do(tmp_path: Any) -> None:
    exc = OSError(errno.EACCES, "Permission denied")
    hint = discovery.permission_hint(str(tmp_path), exc)
    assert hint is not None and "usermod -aG" in hint and discovery.UDEV_RULE in hint
    assert discovery.permission_hint("/dev/x", OSError(errno.ENOENT, "No such file")) is None


def test_ports_command_prints_a_header_and_json(monkeypatch: pytest.MonkeyPatch) -> None:
    from serial.tools import list_ports

    monkeypatch.setattr(list_ports, "comports", lambda: [UNO, BLUETOOTH])
    result = CliRunner().invoke(main, ["ports"])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert lines[0].split() == ["DEVICE", "VID:PID", "SERIAL", "DESCRIPTION"]
    assert lines[1].startswith("*") and "2341:0043" in lines[1] and "[Arduino]" in lines[1]
    assert not lines[2].startswith("*")
    result = CliRunner().invoke(main, ["ports", "--json"])
    doc = json.loads(result.output)
    assert doc["ports"][0] == {
        "device": "/dev/ttyACM0",
        "vid_pid": "2341:0043",
        "serial_number": "85734323",
        "description": "Arduino Uno",
        "likely_board": True,
        "board": "Arduino",
    }
    assert doc["ports"][1]["likely_board"] is False


def test_the_udev_rule_covers_every_id_the_host_marks() -> None:
    from pathlib import Path

    rule = (Path(__file__).resolve().parents[1] / discovery.UDEV_RULE).read_text().lower()
    for vid in discovery.ARDUINO_VIDS:
        assert f'idvendor}}=="{vid:04x}"' in rule
    for vid, pid in discovery.BRIDGE_CHIPS:
        assert f'idvendor}}=="{vid:04x}", attrs{{idproduct}}=="{pid:04x}"' in rule


def test_opening_a_port_without_permission_says_what_to_do(
    tmp_path: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    import os

    from eccbridge.rig.ports import open_port

    if os.geteuid() == 0:
        import serial

        def denied(*args: Any, **kwargs: Any) -> Any:
            raise serial.SerialException(errno.EACCES, "could not open port: Permission denied")

        monkeypatch.setattr(serial, "Serial", denied)  # root may open anything
    device = tmp_path / "ttyFAKE"
    device.write_text("")
    device.chmod(0)
    with pytest.raises(RigConnectionError, match=r"permission denied on .*usermod -aG"):
        open_port(str(device))
