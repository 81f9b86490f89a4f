"""The virtual device: the firmware's behaviour (``firmware.py``) around the physics (``core.py``).

See :class:`~sim_backend.device.core.VirtualDevice`; ``docs/simulator.md`` says how to reach it.
"""

from sim_backend.device.axle import AxleParams, AxleWheel
from sim_backend.device.core import DeviceConfig, VirtualDevice

__all__ = ["AxleParams", "AxleWheel", "DeviceConfig", "VirtualDevice"]
