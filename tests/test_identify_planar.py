"""The planar fit: mu of a run of the transversal wheel, which turns the case."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner
from identify_runs import TrueRig, record, with_pose_noise

from eccbridge.cli import main

TURN = "w1=duty:0.5@0.6s+duty:0@0.5s+duty:1@2s"
"""ident-turn.toml, shortened."""


@pytest.fixture(scope="module")
def turn_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[TrueRig, Path]:
    d = tmp_path_factory.mktemp("turn")
    rig = TrueRig(0.38, 0.35, 0.019, model="planar")
    raw = record(rig, TURN, d / "raw.csv", rate_hz=250)
    return rig, with_pose_noise(raw, d / "run.csv", 0.5e-3, 5)


def test_planar_fit_of_a_turning_run(turn_run: tuple[TrueRig, Path]) -> None:
    rig, run = turn_run
    res = CliRunner().invoke(
        main, ["fit", str(run), "--model", "planar", "--fit", "mu,M0,k", "--no-progress", "--json"]
    )
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    est = {p["name"]: p for p in doc["parameters"]}
    for name, tol in (("mu", 0.02), ("M0_n_m", 0.03), ("k_n_m_s", 0.05)):
        assert est[name]["status"] == "fitted"
        assert abs(est[name]["value"] / getattr(rig, name) - 1) < tol, (name, est[name])
    # one run is no measure of coverage (the line model's tests are): the truth is within
    # three half-widths of the value, and the interval is far narrower than the tolerance
    half = 0.5 * (est["mu"]["high"] - est["mu"]["low"])
    assert abs(est["mu"]["value"] - rig.mu) < 3.0 * half < 0.01 * rig.mu
    assert doc["explained"], doc["problems"]


def test_the_line_model_refuses_a_run_of_the_transversal_wheel(
    turn_run: tuple[TrueRig, Path],
) -> None:
    _rig, run = turn_run
    res = CliRunner().invoke(main, ["fit", str(run), "--no-progress"])
    assert res.exit_code == 2
    assert "no motion of wheel 0" in res.stderr and "--model planar" in res.stderr
