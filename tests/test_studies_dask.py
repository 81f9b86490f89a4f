"""Studies on Dask: a local cluster of 2 worker processes on 127.0.0.1, started here once.

What must hold (issue 19): results stream in as they finish, a failed task is reported and
retried once and never dropped, a lost scheduler is a clear error with the results so far kept.
"""

from __future__ import annotations

import contextlib
import csv
import os
import socket
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import studytasks
from click.testing import CliRunner

from eccbridge.cli import main
from eccbridge.studies import sweep as sweep_mod
from eccbridge.studies.executors import DaskExecutor, ExecutorError, LocalExecutor
from eccbridge.studies.sweep import grid, run_sweep

distributed = pytest.importorskip("distributed", reason="the dask extra is not installed")

TESTS = Path(__file__).resolve().parent
LOCAL_CLUSTERS: dict[str, Any] = {}


@pytest.fixture(scope="module")
def cluster() -> Iterator[str]:
    """Two worker processes on 127.0.0.1 (the tests' own module importable by them)."""
    os.environ["PYTHONPATH"] = os.pathsep.join(
        [str(TESTS), *filter(None, [os.environ.get("PYTHONPATH")])]
    )
    c = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
        dashboard_address=None, silence_logs=50,
    )  # fmt: skip
    LOCAL_CLUSTERS[c.scheduler_address] = c
    try:
        yield c.scheduler_address
    finally:
        with contextlib.suppress(Exception):  # the last test closed its scheduler already
            c.close(timeout=5)


def test_a_sweep_on_dask_gives_the_local_results(cluster: str) -> None:
    cases = grid([0.31, 0.4, 0.52], [-1.0], ["long"], revs=2.0)
    seen: list[int] = []
    with DaskExecutor(cluster) as ex:
        assert ex.workers == 2 and "127.0.0.1" in ex.description
        on_dask = run_sweep(cases, ex, lambda i, r: seen.append(i))
    with LocalExecutor(1) as ex:
        local = run_sweep(cases, ex)
    assert on_dask == local and sorted(seen) == [0, 1, 2]


def test_results_stream_in_as_they_finish(cluster: str) -> None:
    items = [(0, 1.5), (1, 0.05), (2, 0.05), (3, 0.05)]
    arrived: list[tuple[int, float]] = []
    t0 = time.monotonic()
    with DaskExecutor(cluster) as ex:
        for o in ex.run(studytasks.slow_double, items):
            arrived.append((o.index, time.monotonic() - t0))
            assert o.value == 2 * o.index
    order = [i for i, _ in arrived]
    assert sorted(order) == [0, 1, 2, 3] and order[0] != 0  # not in the order submitted
    assert arrived[0][1] < arrived[-1][1] - 0.5  # a quick one came long before the last


def test_a_failed_task_is_reported_retried_once_and_kept(cluster: str, tmp_path: Path) -> None:
    retried: list[tuple[int, str]] = []
    items = [(n, str(tmp_path / "marker")) for n in range(7)]
    with DaskExecutor(cluster) as ex:
        outs = {o.index: o for o in ex.run(studytasks.flaky, items,
                                            lambda i, e: retried.append((i, e)))}  # fmt: skip
    assert sorted(outs) == list(range(7))
    assert outs[3].ok and outs[3].value == 3 and outs[3].attempts == 2
    assert not outs[5].ok and outs[5].attempts == 2 and "always fails" in (outs[5].error or "")
    assert sorted(i for i, _ in retried) == [3, 5]


def test_unreachable_scheduler_is_one_line() -> None:
    with pytest.raises(ExecutorError, match="cannot reach the Dask scheduler"):
        DaskExecutor(f"tcp://127.0.0.1:{_free_port()}", connect_timeout_s=1.0)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_a_lost_scheduler_is_one_line_and_the_results_so_far_stay(
    cluster: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Runs last: it closes the module's scheduler in the middle of a sweep."""
    real_add = sweep_mod.StreamedCsv.add
    rows_seen = [0]

    def add_then_lose(self: sweep_mod.StreamedCsv, result: sweep_mod.SweepResult) -> None:
        real_add(self, result)
        rows_seen[0] += 1
        if rows_seen[0] == 2:  # the scheduler goes away after two results arrived
            LOCAL_CLUSTERS[cluster].sync(LOCAL_CLUSTERS[cluster].scheduler.close)

    monkeypatch.setattr(sweep_mod.StreamedCsv, "add", add_then_lose)
    res = CliRunner().invoke(
        main,
        ["sweep", "--mu", "0.3,0.31,0.32,0.33,0.34,0.35,0.4,0.45,0.5,0.52", "--wheel", "long",
         "--duty", "-1", "--revs", "3", "--scheduler", cluster, "--out", str(tmp_path),
         "--no-progress"],
    )  # fmt: skip
    assert res.exit_code == 1, res.output
    assert res.stderr.count("\n") == 1 and res.stderr.startswith(
        f"eccbridge: error: lost the Dask scheduler at {cluster} after 2 of 10 runs"
    ), res.stderr
    with (tmp_path / "sweep.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 and all(r["status"] == "ok" for r in rows)
