"""The hardware docs agree with the firmware: the wiring diagrams are drawn from cpu_map.h."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[1]


def wiring() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "wiring_diagram", ROOT / "tools" / "wiring_diagram.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["wiring_diagram"] = module
    spec.loader.exec_module(module)
    return module


def test_the_committed_diagrams_are_what_the_pin_map_draws() -> None:
    for path, text in wiring().outputs().items():
        assert path.read_text(encoding="utf-8") == text, (
            f"stale: python tools/wiring_diagram.py ({path.name})"
        )


def test_every_signal_pin_of_the_pin_map_is_in_each_diagram() -> None:
    w = wiring()
    for board in w.BOARDS:
        pins = w.read_pins(board)
        assert pins["ENC0_A"] == 2 and pins["PWM0"] == 5  # the parser reads the real map
        assert pins["SYNC_LED"] == w.FIRST_ANALOG[board]  # "A0" in the map
        for driver in w.DRIVERS:
            svg = w.diagram(board, driver)
            for name, number in pins.items():
                if name == "FAULT_LED" or (name == "STBY" and driver == "l298n"):
                    continue  # on the board itself / not on an L298N
                assert f">{w.pin_label(board, number)}<" in svg, (board, driver, name)


def test_a_moved_pin_moves_in_the_picture(tmp_path: Path) -> None:
    w = wiring()
    text = w.CPU_MAP.read_text(encoding="utf-8").replace(
        "#define PIN_ENC0_B 4", "#define PIN_ENC0_B 17"
    )
    moved = tmp_path / "cpu_map.h"
    moved.write_text(text)
    w.CPU_MAP = moved
    assert w.read_pins("uno")["ENC0_B"] == 17
    assert ">A3<" in w.diagram("uno", "tb6612") and ">D4<" not in w.diagram("uno", "tb6612")


def test_hardware_doc_shows_every_diagram() -> None:
    doc = (ROOT / "docs" / "hardware.md").read_text(encoding="utf-8")
    for path in wiring().outputs():
        assert f"img/{path.name}" in doc


def test_bringup_doc_and_readme_cover_the_commands_items_and_exit_code() -> None:
    import re

    from eccbridge.bringup import check
    from eccbridge.cli import SUBCOMMANDS

    doc = (ROOT / "docs" / "bringup.md").read_text(encoding="utf-8")
    source = Path(check.__file__).read_text(encoding="utf-8")
    items = set(re.findall(r'f"\{name\} (\w+)"', source)) | set(
        re.findall(r'f"wheel \{wheel\} (\w+)"', source)
    )
    assert items >= {"direction", "isolation", "wiring", "encoder", "motor"}
    for item in items:
        assert f"`wheel N {item}`" in doc, item
    for item in ("handshake", "telemetry", "watchdog"):
        assert f"| `{item}` |" in doc
    for setting in check.POLARITY_SETTINGS:
        assert setting in doc
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    for command in ("ports", "firmware", "check", "tune"):
        assert command in SUBCOMMANDS and f"| `eccbridge {command} " in readme, command
    assert "| 8 | the rig failed a bring-up test" in readme
    assert "docs/bringup.md" in readme
