"""Where the sketch's sources are, for the tests that build parts of it with the host's g++.

The plain-C++ files (no Arduino or AVR header) are the firmware's logic and its codec; the
drivers (serial, encoders, motors, board) only build for the AVR.
"""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).parents[1]
SKETCH = ROOT / "firmware" / "arduino" / "eccbridge"
CODEC = [SKETCH / "protocol.cpp", SKETCH / "protocol_messages.cpp"]
"""The frame codec: framing, CRC, COBS and the stream decoder, and the generated message codec."""
LOGIC = [
    *(SKETCH / f"{name}.cpp" for name in ("control", "profile", "motion", "report", "device")),
    SKETCH / "commands.cpp",
    SKETCH / "sync.cpp",
    SKETCH / "settings.cpp",
    *CODEC,
]
"""Everything the host can build of the sketch: the logic and the codec."""
