"""``eccbridge sweep``: a grid of planar-model experiments over any parameter; table and picture.

The grid is the product of ``--param NAME=v1,v2,...`` (repeatable; ``--mu``, ``--duty`` and
``--wheel`` are short for those names), run on local processes or a Dask cluster
(``--scheduler``). Results stream in as runs finish: the progress bar moves, ``sweep.csv`` grows
row by row, a run that fails is reported and retried once, and whatever stops the sweep, the
outputs hold every result so far.
"""

from __future__ import annotations

import sys
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING

import click

from eccbridge.cli.common import OneLineCommand, one_line_errors
from eccbridge.cli.output import Report, json_option
from eccbridge.cli.rerunopts import warn
from eccbridge.cli.studyopts import executor_options
from eccbridge.cli.values import FiniteFloat
from eccbridge.errors import UsageError

if TYPE_CHECKING:
    from click._termui_impl import ProgressBar

TABLE2_MUS = "0.31,0.32,0.34,0.35,0.52"


def grid_axes(
    params: tuple[str, ...],
    profile: object | None,
    short: list[tuple[str, str | None]],
) -> list[tuple[str, list[str]]]:
    """The grid's axes: ``--wheel``, ``--duty``, ``--mu`` (if given), then ``--param`` in
    order. With neither ``--param`` nor ``--profile``: the paper's grid over what is missing of
    wheel (both), duty (1, -1) and mu (Table 2). With only ``--profile``: Table 2's mu."""
    from eccbridge.studies.sweep import parse_param

    axes = []
    for name, text in short:
        if text is None:
            if params or (profile is not None and name != "mu"):
                continue
            text = {"wheel": "long,trans", "duty": "1,-1", "mu": TABLE2_MUS}[name]
        elif profile is not None and name != "mu":
            raise UsageError(f"--{name}: with --profile the profile drives the wheels")
        axes.append(parse_param(f"{name}={text}"))
    return axes + [parse_param(p) for p in params]


@click.command(cls=OneLineCommand, help="Run a grid of planar-model experiments over any "
               "parameter, on all cores or a Dask cluster; table and picture.")  # fmt: skip
@click.option("--param", "params", multiple=True, metavar="NAME=v1,v2,...",
              help="One axis of the grid (repeatable): a planar-model parameter (mu, m1_kg, "
              "h2_m, ...), duty, wheel or revs, or with --profile a segment parameter "
              "(w0.mean, w1.2.peak).")  # fmt: skip
@click.option("--profile", "profile_spec", default=None,
              help="Run this profile (TOML file or inline) on the model instead of one wheel "
              "at a duty.")  # fmt: skip
@click.option("--params", "params_file", type=click.Path(path_type=Path), default=None,
              help="Model parameters (TOML, e.g. written by eccbridge fit) the grid starts "
              "from; the grid's names override them.")  # fmt: skip
@click.option("--mu", "mus", default=None, help=f"Short for --param mu=...: numbers or surface "
              f"names (default with no --param: {TABLE2_MUS}, Table 2).")  # fmt: skip
@click.option("--duty", "duties", default=None, help="Short for --param duty=... (default 1,-1).")
@click.option("--wheel", "wheels", default=None,
              help="Short for --param wheel=... (long, trans; default both).")  # fmt: skip
@click.option(
    "--revs", type=FiniteFloat(), default=11.0, show_default=True, help="Revolutions per run."
)
@executor_options
@click.option("--max-steps", type=int, default=200_000, show_default=True,
              help="Step budget per run; a run beyond it is reported, not dropped.")  # fmt: skip
@click.option(
    "--out",
    "out_dir",
    type=click.Path(path_type=Path),
    default=Path("sweep-out"),
    show_default=True,
    help="Directory for sweep.csv, sweep.md and sweep.svg.",
)
@click.option("--no-progress", is_flag=True, help="No progress bar.")
@json_option
@one_line_errors
def command(
    params: tuple[str, ...],
    profile_spec: str | None,
    params_file: Path | None,
    mus: str | None,
    duties: str | None,
    wheels: str | None,
    revs: float,
    workers: int | None,
    scheduler: str | None,
    max_steps: int,
    out_dir: Path,
    no_progress: bool,
) -> None:
    """Build the grid, run it streaming, write the table and the picture, one summary line."""
    from eccbridge import profiles
    from eccbridge.studies.executors import ExecutorError, make_executor
    from eccbridge.studies.sweep import StreamedCsv, SweepResult, run_sweep, sweep_cases
    from eccbridge.studies.sweep import write_outputs as write
    from sim_backend.model.planar_params import PlanarParams

    if max_steps < 1:
        raise UsageError(f"--max-steps must be >= 1, got {max_steps}")
    if workers is not None and workers < 1:
        raise UsageError(f"--workers must be >= 1, got {workers}")
    try:  # before the runs, which may take minutes: a bad --out fails at once
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--out {out_dir}: {exc.strerror or exc}") from None
    profile = profiles.load(profile_spec) if profile_spec is not None else None
    axes = grid_axes(params, profile, [("wheel", wheels), ("duty", duties), ("mu", mus)])
    base = PlanarParams.from_sources(params_file) if params_file is not None else None
    cases = sweep_cases(axes, profile, revs, max_steps, base)
    results = []
    streamed = None
    bar: ProgressBar[int]
    with (
        make_executor(scheduler, workers) as executor,
        click.progressbar(
            length=len(cases),
            label=f"sweep on {executor.description}",
            file=sys.stderr,
            show_eta=True,
            hidden=no_progress or not sys.stderr.isatty(),
        ) as bar,
    ):
        done: dict[int, SweepResult] = {}

        def on_result(index: int, result: SweepResult) -> None:
            nonlocal streamed
            if streamed is None:
                streamed = StreamedCsv(out_dir / "sweep.csv", [result])
            streamed.add(result)
            done[index] = result
            if result.status.startswith("failed:"):
                warn(f"run {index + 1} failed twice: {result.status[8:]}")
            bar.update(1)

        def on_retry(index: int, error: str) -> None:
            warn(f"run {index + 1} failed ({error}); retrying once")

        try:
            results = run_sweep(cases, executor, on_result, on_retry)
        except (ExecutorError, KeyboardInterrupt):
            kept = [done[i] for i in sorted(done)]
            if streamed is not None:
                streamed.close()
            if kept:
                write(kept, out_dir)
            raise
        finally:
            if streamed is not None:
                streamed.close()
    try:
        csv_path, md_path, svg_path = write(results, out_dir)
    except OSError as exc:
        raise UsageError(f"cannot write to {out_dir}: {exc.strerror or exc}") from None
    bad = sum(r.status != "ok" for r in results)
    report = Report("sweep")
    report.add(
        "runs", len(results), f"{len(results)} runs ({bad} not finished): {csv_path}, {svg_path}"
    )
    report.add("not_finished", bad)
    report.add("files", {"csv": csv_path, "markdown": md_path, "svg": svg_path})
    report.add("results", [asdict(r) for r in results])
    report.emit(err=True)
