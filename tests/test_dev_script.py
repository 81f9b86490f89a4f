"""``./dev demo``: the runtime only, quiet on first use; the license in its current (SPDX) form.

The script runs against a stand-in venv (``ECCBRIDGE_VENV``) whose ``python`` records what it is
asked to do and whose ``eccbridge`` echoes its arguments, so the test checks the script's own
logic in a second, without installing anything.
"""

from __future__ import annotations

import os
import subprocess
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _fake_venv(tmp_path: Path) -> tuple[Path, Path]:
    venv, calls = tmp_path / "venv", tmp_path / "calls.txt"
    (venv / "bin").mkdir(parents=True)
    python = venv / "bin" / "python"
    python.write_text(f'#!/bin/sh\necho "$*" >> {calls}\necho "pip chatter"\necho "banner" >&2\n')
    eccbridge = venv / "bin" / "eccbridge"
    eccbridge.write_text('#!/bin/sh\necho "eccbridge $*"\n')
    for f in (python, eccbridge):
        f.chmod(0o755)
    return venv, calls


def _demo(venv: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "ECCBRIDGE_VENV": str(venv)}
    return subprocess.run(
        [str(ROOT / "dev"), "demo", *args], env=env, capture_output=True, text=True, timeout=60
    )


def test_demo_installs_the_runtime_only_and_quietly(tmp_path: Path) -> None:
    venv, calls = _fake_venv(tmp_path)
    first = _demo(venv, "--no-progress")
    assert first.returncode == 0, first.stderr
    assert calls.read_text().splitlines() == ["-m pip install -e ."]  # no [dev], no extras
    assert (
        first.stderr == f"dev: installing eccbridge (first run only, about a minute) into {venv}\n"
    )
    assert first.stdout.startswith("eccbridge run --port sim:// --profile examples/profiles/forth")
    assert first.stdout.rstrip().endswith("--no-progress")
    assert "pip chatter" not in first.stdout + first.stderr  # pip's output: in the log only
    second = _demo(venv)
    assert second.returncode == 0 and second.stderr == ""  # installed: nothing to say
    assert calls.read_text().count("\n") == 1


def test_a_dev_install_serves_the_demo_too(tmp_path: Path) -> None:
    venv, calls = _fake_venv(tmp_path)
    (venv / ".eccbridge-dev").touch()
    result = _demo(venv)
    assert result.returncode == 0 and result.stderr == "" and not calls.exists()


def test_a_failed_install_shows_its_log(tmp_path: Path) -> None:
    venv, _ = _fake_venv(tmp_path)
    (venv / "bin" / "python").write_text('#!/bin/sh\necho "no network"\nexit 1\n')
    result = _demo(venv)
    assert result.returncode == 1
    assert "no network" in result.stderr and "the install failed" in result.stderr


def test_license_is_an_spdx_expression_with_its_file() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert project["project"]["license"] == "MIT"  # a string, not the deprecated table
    assert project["project"]["license-files"] == ["LICENSE"]
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    # setuptools reads an SPDX string only from version 77 on
    assert "setuptools>=77" in project["build-system"]["requires"]
