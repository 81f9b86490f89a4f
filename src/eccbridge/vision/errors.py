"""Errors of the camera side: tracking that found nothing, a pose stream gone quiet, bad videos.

Each carries its exit code (README table): a missing OpenCV is 1, a file that cannot be used
(unreadable or truncated video, a calibration that is broken or for another camera) is a usage
error (2), a camera that does not open is "device not found" (3), and losing the body (no marker
in any frame, the marker lost longer than allowed, a pose stream that went silent) is 9.
"""

from __future__ import annotations

from eccbridge.errors import EccbridgeError, UsageError


class MissingExtraError(EccbridgeError):
    """An optional dependency (an extra of ``pyproject.toml``) is not installed."""

    exit_code = 1


class VideoError(UsageError):
    """A video that cannot be read, or that breaks before its end."""


class CalibrationError(UsageError):
    """A calibration file that is broken, or that does not fit the camera or video at hand."""


class CameraOpenError(EccbridgeError):
    """A camera (index or device path) that does not open or gives no picture."""

    exit_code = 3


class TrackingError(EccbridgeError):
    """The body was not found, or was lost longer than allowed, or its pose stream went silent."""

    exit_code = 9
