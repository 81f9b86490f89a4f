"""Sweeps over any parameter, profiles on the model, and the local executors' promises."""

from __future__ import annotations

import csv
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest
import studytasks
from click.testing import CliRunner

import eccbridge.cli.sweep as cli_sweep
from eccbridge import profiles
from eccbridge.cli import main
from eccbridge.errors import UsageError
from eccbridge.studies import executors
from eccbridge.studies.executors import Executor, ExecutorError, LocalExecutor, Outcome
from eccbridge.studies.profile_model import run_profile_on_model
from eccbridge.studies.sweep import SweepCase, parse_param, run_case, sweep_cases
from sim_backend.model.planar_params import PlanarParams


def invoke(*args: str) -> tuple[int, str, str]:
    res = CliRunner().invoke(main, ["sweep", *args])
    return res.exit_code, res.stdout, res.stderr


def read(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


# ------------------------------------------------------------------------------ grids


def test_the_grid_is_the_product_first_name_slowest() -> None:
    cases = sweep_cases([("m1_kg", ["0.4", "0.5"]), ("mu", ["0.31", "0.35", "0.5"])], revs=2)
    assert [(dict(c.params)["m1_kg"], c.mu) for c in cases] == [
        (0.4, 0.31), (0.4, 0.35), (0.4, 0.5), (0.5, 0.31), (0.5, 0.35), (0.5, 0.5),
    ]  # fmt: skip
    assert cases[0].planar_params().m1_kg == 0.4 and cases[0].revs == 2


def test_surfaces_by_name_and_a_base_parameter_set() -> None:
    name, values = parse_param("mu=glass,0.31,Plywood")
    assert name == "mu" and [float(v) for v in values] == [0.52, 0.31, 0.34]
    base = PlanarParams(mu=0.4, m1_kg=0.45)
    (case,) = sweep_cases([("duty", ["1"])], base=base)
    assert case.planar_params() == base  # the file's values, mu included
    (case,) = sweep_cases([("m1_kg", ["0.4"])], base=base)
    assert case.planar_params() == PlanarParams(mu=0.4, m1_kg=0.4)  # the grid's name wins


@pytest.mark.parametrize(
    ("axes", "needle"),
    [
        ([("sideways", ["1"])], "not a parameter"),
        ([("mu", ["0.3"]), ("mu", ["0.4"])], "given twice"),
        ([("m1_kg", ["-1"])], "m1_kg must be > 0"),
        ([("duty", ["2"])], "duty must be in [-1, 1]"),
    ],
)
def test_bad_axes_are_usage_errors(axes: list[tuple[str, list[str]]], needle: str) -> None:
    with pytest.raises(UsageError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        sweep_cases(axes)


def test_profile_parameters_change_the_segment() -> None:
    prof = profiles.parse_inline("w0=duty:-1@2rev+duty.pulse:-0.6:-1:200:120@4rev")
    cases = sweep_cases([("w0.2.start_deg", ["100", "200"]), ("w0.revolutions", ["3"])], prof)
    segs = [c.profile.wheels[0] for c in cases if c.profile is not None]
    assert [s[1].params["start_deg"] for s in segs] == [100.0, 200.0]
    assert all(s[0].revolutions == 3.0 and s[1].revolutions == 4.0 for s in segs)
    with pytest.raises(UsageError, match="has no amplitude"):
        sweep_cases([("w0.2.amplitude", ["1"])], prof)
    with pytest.raises(UsageError, match="with --profile the profile drives the wheels"):
        sweep_cases([("duty", ["1"])], prof)


def test_a_profile_case_is_the_model_run_of_that_profile() -> None:
    prof = profiles.parse_inline("w0=duty:-1@4rev")
    res = run_case(SweepCase(0.31, 1.0, "long", profile=prof))
    run = run_profile_on_model(PlanarParams(mu=0.31), prof)
    assert res.status == "ok" and res.displacement_m == run.dx_m > 0.03
    assert res.energy_j == run.energy_j > 0 and res.speed_m_s == run.speed_m_s > 0


# ------------------------------------------------------------------------------ the command


def test_any_parameter_and_a_profile_on_the_command_line(tmp_path: Path) -> None:
    code, _, err = invoke("--param", "m1_kg=0.4,0.5", "--mu", "0.31", "--revs", "2",
                          "--workers", "1", "--out", str(tmp_path / "a"))  # fmt: skip
    assert code == 0, err
    rows = read(tmp_path / "a" / "sweep.csv")
    assert [r["m1_kg"] for r in rows] == ["0.4", "0.5"] and rows[0]["wheel"] == "long"
    assert float(rows[1]["displacement_mm"]) < float(rows[0]["displacement_mm"]) < 0  # duty 1
    code, _, err = invoke("--profile", "w0=duty:-1@4rev", "--param", "mu=0.31,0.52",
                          "--workers", "2", "--out", str(tmp_path / "b"))  # fmt: skip
    assert code == 0, err
    rows = read(tmp_path / "b" / "sweep.csv")
    assert [r["mu"] for r in rows] == ["0.31", "0.52"]
    speeds = [float(r["speed_mm_s"]) for r in rows]
    assert speeds[0] > speeds[1] > 0 and float(rows[0]["energy_j_per_m"]) > 0
    assert "| speed_mm_s |" in (tmp_path / "b" / "sweep.md").read_text()
    assert (tmp_path / "b" / "sweep.svg").read_text().startswith("<svg")


def test_a_fitted_parameter_file_and_surface_names(tmp_path: Path) -> None:
    twin = tmp_path / "twin.toml"
    twin.write_text("m1_kg = 0.4\nmu = 0.9\n")
    runs = {}
    for label, extra in (("file", ["--params", str(twin)]), ("plain", [])):
        code, _, err = invoke("--mu", "glass", "--duty", "1", "--wheel", "long", "--revs", "2",
                              "--workers", "1", "--out", str(tmp_path / label), *extra)  # fmt: skip
        assert code == 0, err
        (runs[label],) = read(tmp_path / label / "sweep.csv")
    assert runs["file"]["mu"] == runs["plain"]["mu"] == "0.52"  # --mu overrides the file's mu
    assert runs["file"]["displacement_mm"] != runs["plain"]["displacement_mm"]  # its m1_kg


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--param", "nonsense=1"], "not a parameter"),
        (["--param", "mu"], "expected NAME=v1,v2"),
        (["--param", "mu=a"], "'a' is neither a number nor a known surface"),
        (["--mu", "glass,nan"], "'nan' is not a finite number"),
        (["--param", "m1_kg=a"], "'a' is not a number"),
        (["--params", "/nonexistent.toml"], "cannot read parameter file"),
        (["--profile", "w0=duty:-1@2rev", "--duty", "1"], "the profile drives the wheels"),
        (["--scheduler", "udp://x"], "expected tcp://HOST:PORT or local:N"),
        (["--scheduler", "local:0"], "N >= 1"),
        (["--scheduler", "local:2", "--workers", "2"], "--workers is for local processes"),
    ],
)
def test_bad_sweeps_are_one_line_exit_2(args: list[str], needle: str, tmp_path: Path) -> None:
    code, _, err = invoke(*args, "--out", str(tmp_path))
    assert code == 2 and err.count("\n") == 1 and needle in err, err


class BreaksAfter(Executor):
    """An executor that delivers ``n`` outcomes in process and then loses its scheduler."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.workers = 1
        self.description = "a failing test executor"

    def run(self, fn: Callable[[Any], Any], items: Sequence[Any],
            on_retry: Any = None) -> Iterator[Outcome[Any, Any]]:  # fmt: skip
        for i, item in enumerate(items[: self.n]):
            yield Outcome(i, item, fn(item), None, 1)
        raise ExecutorError("lost the Dask scheduler at tcp://test after 2 runs")


def test_a_broken_executor_keeps_the_results_so_far(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(executors, "make_executor", lambda scheduler, workers: BreaksAfter(2))
    code, _, err = invoke("--mu", "0.31,0.35,0.4,0.5", "--wheel", "long", "--duty", "-1",
                          "--revs", "2", "--out", str(tmp_path))  # fmt: skip
    assert code == 1 and err.strip() == (
        "eccbridge: error: lost the Dask scheduler at tcp://test after 2 runs"
    )
    rows = read(tmp_path / "sweep.csv")
    assert [r["mu"] for r in rows] == ["0.31", "0.35"] and all(r["status"] == "ok" for r in rows)
    assert (tmp_path / "sweep.md").read_text().count("| long |") == 2
    assert cli_sweep  # the command under test


# ------------------------------------------------------------------------------ executors


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failed_run_is_retried_once_and_never_dropped(workers: int, tmp_path: Path) -> None:
    retried: list[tuple[int, str]] = []
    items = [(n, str(tmp_path / f"m{workers}")) for n in range(7)]
    with LocalExecutor(workers) as ex:
        outs = list(ex.run(studytasks.flaky, items, lambda i, e: retried.append((i, e))))
    by = {o.index: o for o in outs}
    assert sorted(by) == list(range(7))  # every item has an outcome
    assert by[3].ok and by[3].value == 3 and by[3].attempts == 2
    assert not by[5].ok and by[5].error == "ValueError: always fails" and by[5].attempts == 2
    assert sorted(retried) == [(3, "RuntimeError: first attempt fails"),
                               (5, "ValueError: always fails")]  # fmt: skip
    assert all(by[i].attempts == 1 and by[i].value == i for i in (0, 1, 2, 4, 6))


def test_results_stream_in_as_they_finish() -> None:
    items = [(0, 1.0), (1, 0.05), (2, 0.05), (3, 0.05)]
    with LocalExecutor(2) as ex:
        order = [o.index for o in ex.run(studytasks.slow_double, items)]
    assert sorted(order) == [0, 1, 2, 3] and order[-1] == 0  # the slow one last, not first


def test_a_dead_worker_process_loses_no_run(tmp_path: Path) -> None:
    retried: list[tuple[int, str]] = []
    items = [(n, str(tmp_path / "m")) for n in range(6)]
    with LocalExecutor(2) as ex:
        outs = {o.index: o for o in ex.run(studytasks.dies_once, items,
                                            lambda i, e: retried.append((i, e)))}  # fmt: skip
        again = [o.value for o in ex.run(studytasks.slow_double, [(1, 0.0), (2, 0.0)])]
    assert sorted(outs) == list(range(6)) and all(o.ok and o.value == i for i, o in outs.items())
    assert outs[2].attempts == 2 and (2, "the worker process died") in retried
    assert sorted(v for v in again if v is not None) == [2, 4]  # the pool was replaced
