"""Shared test set-up."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import settings

# Property tests check values, not speed: on a loaded 2-core CI machine an example can take
# seconds, so no per-example deadline, and the same examples on every run.
settings.register_profile("eccbridge", deadline=None, derandomize=True)
settings.load_profile("eccbridge")


@pytest.fixture(autouse=True)
def _no_user_config(
    tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    """No test reads the user's ~/.config/eccbridge/config.toml or ECCBRIDGE_* settings."""
    home = tmp_path_factory.mktemp("config-home")
    monkeypatch.setenv("XDG_CONFIG_HOME", str(Path(home)))
    for name in ("ECCBRIDGE_CONFIG", "ECCBRIDGE_BAUD", "ECCBRIDGE_PORT"):
        monkeypatch.delenv(name, raising=False)
