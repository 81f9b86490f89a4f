"""The rig client: open a device (path or URL), handshake, telemetry, commands, safety.

::

    from eccbridge.rig import Rig

    with Rig.open("sim://?mu=0.3") as rig:      # or "/dev/ttyACM0", "socket://host:port"
        rig.set_telemetry(100)
        with rig.subscribe() as samples:
            rig.set_duty(d0=1.0)
            for sample in samples:
                ...
    # the wheels are stopped on the way out, Ctrl-C included
"""

from eccbridge.rig import interrupt
from eccbridge.rig.client import Rig, SampleQueue
from eccbridge.rig.errors import (
    DeviceRefusedError,
    HostTimeoutError,
    ModelStoppedError,
    ProtocolMismatchError,
    RigConnectionError,
    RigTimeoutError,
)
from eccbridge.rig.nack import describe_nack
from eccbridge.rig.ports import (
    DEFAULT_BAUD,
    PORT_HANDLER_GROUP,
    ClockedPort,
    DeviceClock,
    SerialPort,
    device_clock,
    is_url,
    open_port,
)
from eccbridge.rig.samples import DeviceInfo, RigStats, Sample, TimeUnwrapper

__all__ = [
    "DEFAULT_BAUD",
    "PORT_HANDLER_GROUP",
    "ClockedPort",
    "DeviceClock",
    "DeviceInfo",
    "DeviceRefusedError",
    "HostTimeoutError",
    "ModelStoppedError",
    "ProtocolMismatchError",
    "Rig",
    "RigConnectionError",
    "RigStats",
    "RigTimeoutError",
    "Sample",
    "SampleQueue",
    "SerialPort",
    "TimeUnwrapper",
    "describe_nack",
    "device_clock",
    "interrupt",
    "is_url",
    "open_port",
]
