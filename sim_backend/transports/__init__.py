"""Ways to reach the virtual device: the ``sim://`` pyserial URL, a pseudo-terminal, TCP.

Importing this package registers it with pyserial (``serial.protocol_handler_packages``), so that
``serial.serial_for_url("sim://?mu=0.3")`` finds :mod:`.protocol_sim`. The host never names this
package: it loads it through the ``eccbridge.port_handlers`` entry point declared in
``pyproject.toml`` when it meets a ``sim://`` URL, so ``sim_backend`` stays out of the host's
imports otherwise.
"""

from __future__ import annotations

import serial

PACKAGE = "sim_backend.transports"


def register() -> None:
    """Make ``sim://`` URLs known to :func:`serial.serial_for_url` (idempotent)."""
    if PACKAGE not in serial.protocol_handler_packages:
        serial.protocol_handler_packages.append(PACKAGE)


register()
