"""Shared test set-up."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(autouse=True)
def _no_user_config(
    tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    """No test reads the user's ~/.config/eccbridge/config.toml or ECCBRIDGE_* settings."""
    home = tmp_path_factory.mktemp("config-home")
    monkeypatch.setenv("XDG_CONFIG_HOME", str(Path(home)))
    for name in ("ECCBRIDGE_CONFIG", "ECCBRIDGE_BAUD", "ECCBRIDGE_PORT"):
        monkeypatch.delenv(name, raising=False)
