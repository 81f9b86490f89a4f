"""Draw the rig's wiring diagrams (SVG) from the firmware's pin map, so the two never disagree.

    python tools/wiring_diagram.py          # rewrites docs/img/wiring-*.svg

One diagram per board (Uno, Mega 2560) and motor driver (TB6612FNG, L298N). The pins come from
``firmware/arduino/eccbridge/cpu_map.h`` (``#define PIN_... N``, common and per board), so a pin
moved in the firmware moves in the pictures; ``tests/test_bringup_docs.py`` fails when the
committed pictures are stale.
"""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape

ROOT = Path(__file__).resolve().parents[1]
CPU_MAP = ROOT / "firmware" / "arduino" / "eccbridge" / "cpu_map.h"
OUT_DIR = ROOT / "docs" / "img"
FIRST_ANALOG = {"uno": 14, "mega": 54}
"""The pin number of A0."""
BOARDS = {
    "uno": ("Arduino Uno", "__AVR_ATmega328P__"),
    "mega": ("Arduino Mega 2560", "__AVR_ATmega2560__"),
}

# Driver pin names per signal: TB6612FNG and the L298N alternative (ENA/ENB jumpers removed).
DRIVERS = {
    "tb6612": {
        "title": "TB6612FNG",
        "PWM0": "PWMA", "M0_IN1": "AIN1", "M0_IN2": "AIN2",
        "PWM1": "PWMB", "M1_IN1": "BIN1", "M1_IN2": "BIN2",
        "STBY": "STBY", "LOGIC": "VCC", "GND": "GND",
        "OUT": ("AO1", "AO2", "BO1", "BO2"), "SUPPLY": "VM",
    },
    "l298n": {
        "title": "L298N (ENA/ENB jumpers off)",
        "PWM0": "ENA", "M0_IN1": "IN1", "M0_IN2": "IN2",
        "PWM1": "ENB", "M1_IN1": "IN3", "M1_IN2": "IN4",
        "STBY": None, "LOGIC": "+5V", "GND": "GND",
        "OUT": ("OUT1", "OUT2", "OUT3", "OUT4"), "SUPPLY": "+12V",
    },
}  # fmt: skip


def read_pins(board: str) -> dict[str, int]:
    """``PIN_*`` numbers of cpu_map.h for ``board``: the common ones and that board's block."""
    text = CPU_MAP.read_text(encoding="utf-8")
    macro = BOARDS[board][1]
    pins: dict[str, int] = {}
    block: str | None = "common"
    for line in text.splitlines():
        cond = re.match(r"#(if|elif)\s+defined\((\w+)\)", line)
        if cond:
            block = "board" if cond.group(2) == macro else None
            continue
        if re.match(r"#(else|endif)", line) and block != "common":
            block = "common" if line.startswith("#endif") else None
            continue
        m = re.match(r"#define\s+PIN_(\w+)\s+(A?)(\d+)\b", line)
        if m and block is not None:
            analog = FIRST_ANALOG[board] if m.group(2) else 0  # A0 is pin 14 on the Uno
            pins[m.group(1)] = analog + int(m.group(3))
    return pins


def pin_label(board: str, number: int) -> str:
    """Arduino's name of a pin (D5, or A0 for the analogue pins used as digital)."""
    first_analog = FIRST_ANALOG[board]
    return f"A{number - first_analog}" if number >= first_analog else f"D{number}"


@dataclass
class Svg:
    """A tiny SVG writer: boxes, labelled pins and wires."""

    width: int
    height: int

    def __post_init__(self) -> None:
        self.parts: list[str] = []

    def box(self, x: float, y: float, w: float, h: float, title: str, fill: str) -> None:
        self.parts.append(
            f'<rect x="{x}" y="{y}" width="{w}" height="{h}" rx="8" fill="{fill}" '
            f'stroke="#333" stroke-width="1.5"/>'
        )
        self.text(x + w / 2, y + 20, title, anchor="middle", weight="bold")

    def text(self, x: float, y: float, s: str, anchor: str = "start", weight: str = "normal",
             size: int = 12, color: str = "#111") -> None:  # fmt: skip
        self.parts.append(
            f'<text x="{x}" y="{y}" font-family="sans-serif" font-size="{size}" '
            f'font-weight="{weight}" text-anchor="{anchor}" fill="{color}">{escape(s)}</text>'
        )

    def wire(self, points: list[tuple[float, float]], color: str, label: str = "") -> None:
        path = " ".join(f"{x},{y}" for x, y in points)
        self.parts.append(
            f'<polyline points="{path}" fill="none" stroke="{color}" stroke-width="2"/>'
        )
        for x, y in (points[0], points[-1]):
            self.parts.append(f'<circle cx="{x}" cy="{y}" r="3" fill="{color}"/>')
        if label:
            (x0, y0), (x1, _y1) = points[0], points[1]
            self.text((x0 + x1) / 2, y0 - 4, label, anchor="middle", size=10, color=color)

    def render(self) -> str:
        body = "\n".join(self.parts)
        return (
            f'<svg xmlns="http://www.w3.org/2000/svg" width="{self.width}" height="{self.height}" '
            f'viewBox="0 0 {self.width} {self.height}">\n'
            f'<rect width="100%" height="100%" fill="white"/>\n{body}\n</svg>\n'
        )


COLORS = {"pwm": "#c0392b", "dir": "#2471a3", "enc": "#1e8449", "power": "#b9770e",
          "gnd": "#333333", "stby": "#7d3c98", "sync": "#d35400"}  # fmt: skip


def diagram(board: str, driver: str) -> str:
    """The SVG of one board with one driver, two motors with encoders, supply and sync LED."""
    pins = read_pins(board)
    d = DRIVERS[driver]
    svg = Svg(980, 690)
    title = f"eccbridge wiring: {BOARDS[board][0]} + {d['title']}"
    svg.text(20, 28, title, weight="bold", size=16)
    ax, aw = 30, 190
    dx, dw = 430, 170
    mx, mw = 770, 190
    svg.box(ax, 50, aw, 600, BOARDS[board][0], "#e8f4fd")
    svg.box(dx, 50, dw, 340, str(d["title"]).split(" (")[0], "#fdf2e9")
    y = 90
    rows: list[tuple[str, str, str, str]] = []  # (arduino label, driver pin, color kind, signal)
    for sig, kind in (("PWM0", "pwm"), ("M0_IN1", "dir"), ("M0_IN2", "dir"), ("PWM1", "pwm"),
                      ("M1_IN1", "dir"), ("M1_IN2", "dir"), ("STBY", "stby")):  # fmt: skip
        target = d[sig]
        if target is None:
            continue
        rows.append((pin_label(board, pins[sig]), str(target), kind, sig))
    logic = "logic supply" if driver == "tb6612" else "logic supply: only with the 5V-EN jumper off"
    rows.append(("5V", str(d["LOGIC"]), "power", logic))
    rows.append(("GND", str(d["GND"]), "gnd", "common ground"))
    for label, target, kind, sig in rows:
        svg.text(ax + aw - 8, y + 4, label, anchor="end")
        svg.text(dx + 8, y + 4, target)
        svg.wire([(ax + aw, y), (dx, y)], COLORS[kind], sig.replace("_", " ").lower())
        y += 34
    # Driver outputs to the motors, supply to the driver.
    outs = d["OUT"]
    assert isinstance(outs, tuple)
    for i, (name, my) in enumerate(zip(outs, (100, 130, 230, 260), strict=True)):
        oy = 100 + 30 * i
        svg.text(dx + dw - 8, oy + 4, name, anchor="end")
        bend = dx + dw + 60 + 10 * i
        svg.wire([(dx + dw, oy), (bend, oy), (bend, my), (mx, my)], "#555")
    svg.box(mx, 60, mw, 100, "Motor 0", "#eafaf1")
    svg.text(mx + 10, 104, "M+  (phi increasing)")
    svg.text(mx + 10, 134, "M-")
    svg.text(mx + mw / 2, 154, "longitudinal eccentric", anchor="middle", size=10)
    svg.box(mx, 190, mw, 100, "Motor 1", "#eafaf1")
    svg.text(mx + 10, 234, "M+  (phi increasing)")
    svg.text(mx + 10, 264, "M-")
    svg.text(mx + mw / 2, 284, "transversal eccentric", anchor="middle", size=10)
    # Motor supply on the driver's power pins.
    for name, py, kind in ((str(d["SUPPLY"]), 330, "power"), ("GND", 360, "gnd")):
        svg.text(dx + dw - 8, py + 4, name, anchor="end")
        svg.wire([(dx + dw, py), (mx, py)], COLORS[kind], "")
    svg.box(mx, 296, mw, 84, "Motor supply", "#fef9e7")
    svg.text(mx + 10, 334, "+  6-12 V, >= 2 A")
    svg.text(mx + 10, 364, "-  (joined to the Arduino's GND)", size=11)
    # Encoders (on the motor shafts): A, B, supply, ground.
    ey = 450
    svg.box(mx, ey - 40, mw, 160, "Encoders (motor shafts)", "#eafaf1")
    for label, name, kind in (
        (pin_label(board, pins["ENC0_A"]), "encoder 0 A", "enc"),
        (pin_label(board, pins["ENC0_B"]), "encoder 0 B", "enc"),
        (pin_label(board, pins["ENC1_A"]), "encoder 1 A", "enc"),
        (pin_label(board, pins["ENC1_B"]), "encoder 1 B", "enc"),
        ("5V", "encoder VCC", "power"),
        ("GND", "encoder GND", "gnd"),
    ):
        svg.text(ax + aw - 8, ey + 4, label, anchor="end")
        svg.text(mx + 8, ey + 4, name)
        svg.wire([(ax + aw, ey), (dx - 20, ey), (dx - 20, ey), (mx, ey)], COLORS[kind], "")
        ey += 20
    if "SYNC_LED" in pins:
        ly = ey + 26
        svg.text(ax + aw - 8, ly + 4, pin_label(board, pins["SYNC_LED"]), anchor="end")
        svg.wire([(ax + aw, ly), (dx - 40, ly)], COLORS["sync"], "sync LED + 330 ohm to GND")
        svg.text(dx - 36, ly + 4, "LED in the camera's view")
    svg.text(20, 680, "Motor supply and Arduino share one ground. Encoder A channels need the "
             "external-interrupt pins shown.", size=11)  # fmt: skip
    return svg.render()


def outputs() -> dict[Path, str]:
    """Every diagram, by the file it belongs in."""
    return {
        OUT_DIR / f"wiring-{board}-{driver}.svg": diagram(board, driver)
        for board in BOARDS
        for driver in DRIVERS
    }


def main() -> int:
    for path, text in outputs().items():
        path.write_text(text, encoding="utf-8")
        print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
