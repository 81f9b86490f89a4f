"""Finding external tools for tests: skip when a tool is missing, unless CI demands it.

With ``ECCBRIDGE_REQUIRE_FIRMWARE_TOOLS=1`` (set by ``.ci/run``) a missing tool fails the test
instead, so that CI can never pass by silently skipping the firmware checks.
"""

from __future__ import annotations

import os
import shutil

import pytest

REQUIRE_ENV = "ECCBRIDGE_REQUIRE_FIRMWARE_TOOLS"


def tools_required() -> bool:
    """Whether missing tools must fail the tests rather than skip them."""
    return os.environ.get(REQUIRE_ENV, "") == "1"


def require_tool(name: str) -> str:
    """The path of executable ``name``; skips the test (or fails it, in CI) if it is missing."""
    path = shutil.which(name)
    if path is not None:
        return path
    reason = f"{name} not found on PATH"
    if tools_required():
        pytest.fail(f"{reason} and {REQUIRE_ENV}=1", pytrace=False)
    pytest.skip(reason)
