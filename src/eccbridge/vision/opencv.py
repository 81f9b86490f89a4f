"""OpenCV is the ``vision`` extra: imported only by the commands that track, calibrate or film.

The pose sources that need no picture (UDP) and the clock fitting work without it; everything
that does need it calls :func:`require_opencv` first, so a missing package is one line that names
the extra rather than an ``ImportError``'s traceback.
"""

from __future__ import annotations

import importlib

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
