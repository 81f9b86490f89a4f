"""Errors of the rig client: the port, the handshake, and the device's answers."""

from eccbridge.errors import EccbridgeError


class RigConnectionError(EccbridgeError):
    """The port could not be opened, or was lost while in use."""

    exit_code = 3


class RigTimeoutError(RigConnectionError):
    """The device did not answer in time (no handshake reply, no acknowledgement)."""


class HostTimeoutError(RigConnectionError):
    """The device's host watchdog tripped: it heard nothing valid from the host for too long,
    stopped the wheels and aborted its profiles, so the work under way cannot go on."""


class ModelStoppedError(EccbridgeError):
    """A simulated device's physical model stopped (lift-off, a singular system, its step
    budget): the body no longer moves, so the work under way cannot go on."""

    exit_code = 6


class ProtocolMismatchError(EccbridgeError):
    """Host and device speak different protocol versions or message schemas."""

    exit_code = 4


class DeviceRefusedError(EccbridgeError):
    """The device answered a command with a NACK; ``code`` is the protocol's error number."""

    exit_code = 5

    def __init__(self, message: str, code: int = 0) -> None:
        super().__init__(message)
        self.code = code
