"""The Arduino firmware's logic, ported line by line to Python, in single precision.

The virtual device must *behave as the firmware does*, so this package is a port, not a
re-design: one module per file of ``firmware/arduino/eccbridge`` that runs on the host
(:mod:`.config`, :mod:`.control`, :mod:`.profile`, :mod:`.safety`, :mod:`.motion`,
:mod:`.report`, :mod:`.device`, :mod:`.commands`, :mod:`.sync`, :mod:`.settings`,
:mod:`.protocol`), and of the drivers as far as the virtual board needs them (:mod:`.encoders`,
:mod:`.motors`, :mod:`.storage`), each class or function named after the C++ one it mirrors; the
sketch's ``loop()`` and its hardware (UART, encoders, motors, EEPROM) are
:class:`sim_backend.device.core.VirtualDevice`. The firmware computes in IEEE binary32; the port
rounds after every operation (:func:`f32`) in the C++ order of evaluation, so that fed the same
bytes and counts it produces the *same bytes and duties*: ``tests/test_sim_device_firmware.py``
compiles the C++ with g++, replays a recorded session through it and compares bit for bit.

The constants are not copied by hand: :mod:`.protocol_defs` (message types, sizes, error codes,
flags, limits) and :mod:`.config_defaults` (the compile-time options) are generated from the
protocol's one table (``src/eccbridge/protocol/table.py``) together with the sketch's
``protocol_defs.h`` and ``config_defaults.h``, and a test fails when either is stale.
"""

from .commands import CAPABILITIES_FW, telemetry_divider
from .config import (
    CONTROL_PERIOD_US,
    FW_VERSION,
    N_WHEELS,
    RX_RING_BYTES,
    TX_RING_BYTES,
    max_telemetry_hz,
)
from .config_defaults import BAUD, CONTROL_RATE_HZ, ENCODER_CPR, MAX_PROFILE_POINTS
from .control import CountScale, bits, f32, pwm8, wrap_i32
from .device import Device, LinkStats, duty_q15
from .report import EVENT_WIRE_BYTES, TELEMETRY_WIRE_BYTES, TxPort
from .settings import SETTINGS_IMAGE_SIZE

SPEED_SCALE = CountScale(ENCODER_CPR).speed_scale
"""The speed estimate's rad/s per count of window difference at the default counts per rev."""

__all__ = [
    "BAUD",
    "CAPABILITIES_FW",
    "CONTROL_PERIOD_US",
    "CONTROL_RATE_HZ",
    "ENCODER_CPR",
    "EVENT_WIRE_BYTES",
    "FW_VERSION",
    "MAX_PROFILE_POINTS",
    "N_WHEELS",
    "RX_RING_BYTES",
    "SETTINGS_IMAGE_SIZE",
    "SPEED_SCALE",
    "TELEMETRY_WIRE_BYTES",
    "TX_RING_BYTES",
    "CountScale",
    "Device",
    "LinkStats",
    "TxPort",
    "bits",
    "duty_q15",
    "f32",
    "max_telemetry_hz",
    "pwm8",
    "telemetry_divider",
    "wrap_i32",
]
