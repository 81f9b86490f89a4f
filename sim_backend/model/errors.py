"""Errors of the physical model."""

from eccbridge.errors import EccbridgeError


class ModelError(EccbridgeError):
    """The physical model left its domain of validity (lift-off, singular mass matrix)."""

    exit_code = 6
