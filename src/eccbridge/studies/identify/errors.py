"""The identification's own failure: a model that does not explain the run it was given."""

from __future__ import annotations

from eccbridge.errors import EccbridgeError


class ModelMismatchError(EccbridgeError):
    """The fitted model does not explain the run (its residuals are far above the noise).

    Raised after the results were shown, so that the user sees the numbers and the pictures
    that make the case; no parameter file is written.
    """

    exit_code = 10
