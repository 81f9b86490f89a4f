"""``config.h``: the values the sketch derives from its options (``config_defaults``).

The options themselves are generated (:mod:`.config_defaults`, from the table that writes the
sketch's ``config_defaults.h``); what ``config.h`` computes from them is ported here.
"""

from __future__ import annotations

from .config_defaults import BAUD, CONTROL_RATE_HZ, FW_MAJOR, FW_MINOR, FW_PATCH, RX_RING, TX_RING
from .protocol import wire_size
from .protocol_defs import PL_TELEMETRY

N_WHEELS = 2
"""``ECCB_N_WHEELS``."""
CONTROL_PERIOD_US = 1_000_000 // CONTROL_RATE_HZ
"""``ECCB_CONTROL_PERIOD_US``."""
FW_VERSION = (FW_MAJOR, FW_MINOR, FW_PATCH)
TX_RING_BYTES = TX_RING - 1
"""serial.cpp: an ``ECCB_TX_RING``-slot transmit ring with one slot kept empty."""
RX_RING_BYTES = RX_RING
"""serial.cpp: the receive ring."""


def max_telemetry_hz(baud: int = BAUD, control_rate_hz: int = CONTROL_RATE_HZ) -> int:
    """``ECCB_MAX_TELEMETRY_HZ``: 80% of the line for TELEMETRY frames, not above the control rate.

    ``baud * 8 / (100 * 56)``: baud / 10 bytes per second, 80 % of them, 56 bytes per frame.
    """
    return min(baud * 8 // (100 * wire_size(PL_TELEMETRY)), control_rate_hz)
