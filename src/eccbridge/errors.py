"""The exception tree of eccbridge.

Every error the library raises on purpose derives from :class:`EccbridgeError`, so that the CLI can
turn any of them into one clear line and a non-zero exit code. Each class carries the exit code the
CLI uses for it (the table is in the README).
"""


class EccbridgeError(Exception):
    """Base of every deliberate eccbridge error."""

    exit_code = 1


class UsageError(EccbridgeError):
    """Bad input from the user: an unknown parameter, a value out of range, a broken file."""

    exit_code = 2


class RigConnectionError(EccbridgeError):
    """The port could not be opened, or was lost while in use."""

    exit_code = 3


class RigTimeoutError(RigConnectionError):
    """The device did not answer in time (no handshake reply, no acknowledgement)."""


class ProtocolMismatchError(EccbridgeError):
    """Host and device speak different protocol versions or message schemas."""

    exit_code = 4


class DeviceRefusedError(EccbridgeError):
    """The device answered a command with a NACK; ``code`` is the protocol's error number."""

    exit_code = 5

    def __init__(self, message: str, code: int = 0) -> None:
        super().__init__(message)
        self.code = code


class ModelError(EccbridgeError):
    """The physical model left its domain of validity (lift-off, singular mass matrix)."""

    exit_code = 6


class GotoError(EccbridgeError):
    """A controller did not reach its target in time, or the body does not follow the wheel."""

    exit_code = 7


EXIT_INTERRUPTED = 130
"""Exit code after Ctrl-C, as shells report a SIGINT death."""
