"""The paper's ``forth`` run through ``eccbridge run`` in-process, for the tests that compare runs.

Kept apart so that each comparison (firmware against virtual device, planar against line body)
runs it the same way and can look inside the device it ran on.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

import eccbridge.rig.client as rig_client
from eccbridge.cli import main

PROFILE = Path(__file__).resolve().parents[1] / "examples" / "profiles" / "forth.toml"


def run(
    url: str, csv_path: Path, monkeypatch: pytest.MonkeyPatch
) -> tuple[Any, list[dict[str, str]]]:
    """``eccbridge run`` in-process; returns the device it ran on and the CSV rows."""
    links: list[Any] = []
    real_open = rig_client.open_port

    def recording_open(port: str, baud: int = rig_client.DEFAULT_BAUD) -> Any:
        opened = real_open(port, baud)
        links.append(opened.link)  # type: ignore[attr-defined]
        return opened

    monkeypatch.setattr(rig_client, "open_port", recording_open)
    res = CliRunner().invoke(
        main, ["run", "--port", url, "--profile", str(PROFILE), "--csv", str(csv_path),
               "--no-progress"],
    )  # fmt: skip
    assert res.exit_code == 0, res.stderr
    with csv_path.open() as f:
        rows = list(csv.DictReader(f))
    return links[-1].device, rows
