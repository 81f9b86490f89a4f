"""The virtual device: the firmware's behaviour (``firmware.py``) around the physics (``core.py``).

See :class:`~sim_backend.device.core.VirtualDevice`; ``docs/simulator.md`` says how to reach it.
The physics behind both wheels is a body of :mod:`.body` (planar by default, or the 1-D line).
"""

from sim_backend.device.axle import AxleParams, AxleWheel
from sim_backend.device.body import Body, BodyModel, LineBody, LineModel, PlanarBody, PlanarModel
from sim_backend.device.core import DeviceConfig, VirtualDevice

__all__ = [
    "AxleParams",
    "AxleWheel",
    "Body",
    "BodyModel",
    "DeviceConfig",
    "LineBody",
    "LineModel",
    "PlanarBody",
    "PlanarModel",
    "VirtualDevice",
]
