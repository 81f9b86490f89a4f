"""Errors of the host-side controllers."""

from eccbridge.errors import EccbridgeError


class GotoError(EccbridgeError):
    """A controller did not reach its target in time, or the body does not follow the wheel."""

    exit_code = 7
