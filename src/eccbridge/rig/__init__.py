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

from eccbridge.rig.client import (
    DEFAULT_BAUD,
    Rig,
    SampleQueue,
    SerialPort,
    describe_nack,
    is_url,
    open_port,
)
from eccbridge.rig.samples import DeviceInfo, RigStats, Sample, TimeUnwrapper

__all__ = [
    "DEFAULT_BAUD",
    "DeviceInfo",
    "Rig",
    "RigStats",
    "Sample",
    "SampleQueue",
    "SerialPort",
    "TimeUnwrapper",
    "describe_nack",
    "is_url",
    "open_port",
]
