"""Shared test set-up, and session fixtures shared by several test modules."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import settings
from identify_runs import IDENT_SHORT, TrueRig, record, with_pose_noise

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


@pytest.fixture(scope="session")
def ident_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[TrueRig, Path]:
    """One short identification run of a known line rig, 0.5 mm pose noise (recorded once)."""
    rig = TrueRig(mu=0.34, M0_n_m=0.36, k_n_m_s=0.018)
    d = tmp_path_factory.mktemp("ident")
    raw = record(rig, IDENT_SHORT, d / "run.csv", rate_hz=250)
    return rig, with_pose_noise(raw, d / "noisy.csv", 0.5e-3, 7)
