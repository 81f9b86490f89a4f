"""``eccbridge sweep`` on a tiny grid: table, picture, worker-independence, one-line errors."""

from __future__ import annotations

import csv
from pathlib import Path

from click.testing import CliRunner

from eccbridge.cli import main
from eccbridge.studies.sweep import grid, run_grid


def test_tiny_grid_table_and_picture(tmp_path: Path) -> None:
    res = CliRunner().invoke(
        main,
        ["sweep", "--mu", "0.31,0.52", "--duty", "1", "--wheel", "long", "--revs", "3",
         "--workers", "2", "--out", str(tmp_path)],
    )  # fmt: skip
    assert res.exit_code == 0, res.stderr
    rows = list(csv.DictReader((tmp_path / "sweep.csv").open()))
    assert [r["mu"] for r in rows] == ["0.31", "0.52"]
    assert all(r["status"] == "ok" for r in rows)
    d = [abs(float(r["displacement_mm"])) for r in rows]
    assert d[0] > d[1] > 0.0  # less friction, more displacement (Fig. 3's trend)
    assert (tmp_path / "sweep.svg").read_text().startswith("<svg")
    assert "| wheel |" in (tmp_path / "sweep.md").read_text()
    assert len(res.stderr.strip().splitlines()) == 1


def test_workers_do_not_change_the_results() -> None:
    cases = grid([0.31, 0.4], [-1.0], ["long"], revs=2.0)
    seen: list[tuple[int, int]] = []
    assert run_grid(cases, 1) == run_grid(cases, 2, lambda n, total: seen.append((n, total)))
    assert seen == [(1, 2), (2, 2)]  # progress after each case


def test_bad_inputs_are_one_line_exit_2(tmp_path: Path) -> None:
    for args in (
        ["--mu", "abc"],
        ["--wheel", "sideways"],
        ["--duty", "2"],
        ["--revs", "x"],
        ["--workers", "0"],
    ):
        res = CliRunner().invoke(main, ["sweep", *args, "--out", str(tmp_path)])
        assert res.exit_code == 2, (args, res.output)
        assert len(res.stderr.strip().splitlines()) == 1
        assert res.stderr.startswith("eccbridge: error:")
