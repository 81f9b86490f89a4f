"""The gait search: outputs, and the best profile validated in the loop on the virtual device.

(Its run through the firmware in simavr is in ``test_firmware_steer.py``.)
"""

from __future__ import annotations

import builtins
import csv
import json
import math
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from eccbridge import profiles
from eccbridge.cli import main
from eccbridge.rig import Rig
from eccbridge.studies import optimize as opt
from eccbridge.studies.executors import LocalExecutor
from sim_backend.model.planar_params import PlanarParams

MU = 0.31


@pytest.fixture(scope="module")
def searched() -> opt.SearchResult:
    with LocalExecutor(2) as ex:
        return opt.search("pulse", "speed", PlanarParams(mu=MU), ex, budget=10, revs=6.0,
                          warmup_revs=1.0)  # fmt: skip


def test_the_search_keeps_every_trial_and_finds_at_least_forth(
    searched: opt.SearchResult,
) -> None:
    assert len(searched.results) == 10
    assert [r.trial.number for r in searched.results] == list(range(10))
    base = opt.baseline_forth(PlanarParams(mu=MU), 6.0, 1.0)
    assert searched.best is not None and searched.best.speed >= base.speed * (1 - 1e-9)
    assert base.speed > 0.02 and math.isfinite(base.energy_per_unit) and base.off_axis < 1e-6
    front = opt.pareto_front(searched.results)
    assert front and all(
        not (o.speed > r.speed and o.energy_per_unit < r.energy_per_unit)
        for r in front for o in searched.results if o.status == "ok"
    )  # fmt: skip


def test_the_best_profile_runs_on_the_virtual_device_at_the_predicted_speed(
    searched: opt.SearchResult, tmp_path: Path
) -> None:
    """The best and a real pulse gait (base != peak), each within 5% of the prediction."""
    assert searched.best is not None
    pulses = [r for r in opt.ranked(searched)
              if dict(r.trial.values)["base"] != dict(r.trial.values)["peak"]]  # fmt: skip
    for result in [searched.best, *pulses[:1]]:
        path = tmp_path / f"trial{result.trial.number}.toml"
        path.write_text(opt.profile_toml(result, "speed"))
        assert profiles.load(str(path)).wheels[0] == result.trial.profile().wheels[0]
        with Rig.open(f"sim://?lockstep=1&mu={MU}") as rig:
            measured = opt.measure_on_rig(rig, result)
        print(f"trial {result.trial.number}: predicted {result.speed * 1e3:.2f} mm/s, "
              f"measured {measured * 1e3:.2f} mm/s")  # fmt: skip
        assert measured == pytest.approx(result.speed, rel=0.05)


def test_efficiency_needs_a_minimum_speed() -> None:
    stalled = opt.GaitResult(opt.GaitTrial(0, "pulse", (), PlanarParams(), 6, 1), 0.001, 5.0,
                             0.0, 0.001, 1.0, "ok")  # fmt: skip
    assert opt.feasible(stalled, "speed", 0.005)
    assert not opt.feasible(stalled, "efficiency", 0.005)


def test_the_command_writes_its_outputs(tmp_path: Path) -> None:
    res = CliRunner().invoke(
        main,
        ["optimize", "--surface", "glass", "--budget", "4", "--revs", "5", "--warmup", "1",
         "--workers", "1", "--out", str(tmp_path), "--no-progress"],
    )  # fmt: skip
    assert res.exit_code == 0, res.stderr
    assert "search: pulse, objective speed, mu 0.52, 4 trials" in res.stdout
    assert "forth (open-loop duty -1): speed" in res.stdout
    with (tmp_path / "trials.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["trial"] for r in rows] == ["0", "1", "2", "3"] and "width_deg" in rows[0]
    assert profiles.load(str(tmp_path / "best.toml")).name == "pulse-speed-mu0.52"
    assert (tmp_path / "pareto.svg").read_text().count("Pareto front") == 1
    assert "| forth (duty -1) |" in (tmp_path / "trials.md").read_text()
    res = CliRunner().invoke(
        main,
        ["optimize", "--surface", "glass", "--budget", "2", "--revs", "5", "--warmup", "1",
         "--workers", "1", "--out", str(tmp_path / "j"), "--no-progress", "--json"],
    )  # fmt: skip
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)  # the whole of standard output is one document
    assert doc["command"] == "optimize" and doc["trials"] == 2 and doc["family"] == "pulse"
    assert doc["best"]["speed"] > 0 and "width_deg" in doc["best"]["values"]
    assert doc["baseline_forth"]["status"] == "ok" and Path(doc["files"]["trials"]).exists()


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--mu", "0.3", "--surface", "glass"], "one of them"),
        ([], "one of them"),
        (["--surface", "ice"], "unknown surface 'ice'"),
        (["--mu", "0.3", "--family", "hop"], "Invalid value for '--family'"),
        (["--mu", "0.3", "--budget", "0"], "--budget must be >= 1"),
        (["--mu", "0.3", "--revs", "3"], "at least 3 more than the warm-up"),
        (["--mu", "0.3", "--param", "nope=1"], "unknown planar parameter"),
    ],
)
def test_bad_searches_are_one_line_exit_2(args: list[str], needle: str, tmp_path: Path) -> None:
    res = CliRunner().invoke(main, ["optimize", *args, "--out", str(tmp_path), "--no-progress"])
    assert res.exit_code == 2 and res.stderr.count("\n") == 1 and needle in res.stderr, res.stderr


@pytest.mark.parametrize(
    ("module", "args", "needle"),
    [
        ("optuna", ["optimize", "--mu", "0.3"], "the 'optimize' extra"),
        ("distributed", ["sweep", "--scheduler", "local:2"], "the 'dask' extra"),
    ],
)
def test_a_missing_extra_is_one_line_naming_it(
    module: str, args: list[str], needle: str, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    real_import = builtins.__import__

    def no_extra(name: str, *a: Any, **k: Any) -> Any:
        if name == module or name.startswith(module + "."):
            raise ImportError(f"No module named {module!r}")
        return real_import(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_extra)
    res = CliRunner().invoke(main, [*args, "--out", str(tmp_path)])
    assert res.exit_code == 2 and res.stderr.count("\n") == 1 and needle in res.stderr, res.stderr
