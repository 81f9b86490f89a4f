"""OpenCV is the ``vision`` extra: imported only by the commands that track, calibrate or film.

The pose sources that need no picture (UDP) and the clock fitting work without it; everything
that does need it calls :func:`require_opencv` first, so a missing package is one line that names
the extra rather than an ``ImportError``'s traceback.
"""

from __future__ import annotations

import importlib
import os

from eccbridge.vision.errors import MissingExtraError

INSTALL_HINT = "pip install 'eccbridge[vision]' (opencv-python-headless)"


def require_opencv(what: str = "this command") -> None:
    """Raise :class:`MissingExtraError` naming the extra when OpenCV cannot be imported."""
    try:
        importlib.import_module("cv2")
    except ImportError:
        raise MissingExtraError(
            f"{what} needs OpenCV, the 'vision' extra: {INSTALL_HINT}"
        ) from None


def quiet_opencv() -> None:
    """Keep OpenCV's and libav's own warnings off the terminal: a camera that does not open or
    a truncated file is reported once, in our own one line (an error still reaches us)."""
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    import cv2

    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
