"""``eccbridge sweep``: a grid of planar-model experiments over all cores; table and picture."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

import click

from eccbridge.cli.common import OneLineCommand, one_line_errors
from eccbridge.errors import UsageError

if TYPE_CHECKING:
    from click._termui_impl import ProgressBar


def _floats(text: str, what: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise UsageError(f"--{what}: expected comma-separated numbers, got {text!r}") from None
    if not values:
        raise UsageError(f"--{what}: no values")
    return values


@click.command(cls=OneLineCommand, help="Run a grid of planar-model experiments over all cores.")
@click.option(
    "--mu",
    "mus",
    default="0.31,0.32,0.34,0.35,0.52",
    show_default=True,
    help="Friction coefficients (Table 2), comma-separated.",
)
@click.option(
    "--duty",
    "duties",
    default="1,-1",
    show_default=True,
    help="Signed duties (sense of rotation), comma-separated.",
)
@click.option(
    "--wheel",
    "wheels",
    default="long,trans",
    show_default=True,
    help="Which wheel: long, trans (comma-separated).",
)
@click.option("--revs", type=float, default=11.0, show_default=True, help="Revolutions per run.")
@click.option("--workers", type=int, default=None, help="Processes (default: all cores).")
@click.option(
    "--max-steps",
    type=int,
    default=200_000,
    show_default=True,
    help="Step budget per run; a run beyond it is reported, not dropped.",
)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(path_type=Path),
    default=Path("sweep-out"),
    show_default=True,
    help="Directory for sweep.csv, sweep.md and sweep.svg.",
)
@click.option("--no-progress", is_flag=True, help="No progress bar.")
@one_line_errors
def command(
    mus: str,
    duties: str,
    wheels: str,
    revs: float,
    workers: int | None,
    max_steps: int,
    out_dir: Path,
    no_progress: bool,
) -> None:
    """Run the grid, write the table and the picture, print one summary line."""
    from dataclasses import replace

    from eccbridge.studies.sweep import grid, run_grid, write_outputs

    if max_steps < 1:
        raise UsageError(f"--max-steps must be >= 1, got {max_steps}")
    if workers is not None and workers < 1:
        raise UsageError(f"--workers must be >= 1, got {workers}")
    try:  # before the runs, which may take minutes: a bad --out fails at once
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--out {out_dir}: {exc.strerror or exc}") from None
    cases = grid(
        _floats(mus, "mu"),
        _floats(duties, "duty"),
        [w.strip() for w in wheels.split(",") if w.strip()],
        revs,
    )
    cases = [replace(c, max_steps=max_steps) for c in cases]
    bar: ProgressBar[int]
    with click.progressbar(
        length=len(cases),
        label="sweep",
        file=sys.stderr,
        show_eta=True,
        hidden=no_progress or not sys.stderr.isatty(),
    ) as bar:
        done = [0]

        def on_progress(n: int, _total: int) -> None:
            bar.update(n - done[0])
            done[0] = n

        results = run_grid(cases, workers, on_progress)
    try:
        csv_path, _md, svg_path = write_outputs(results, out_dir)
    except OSError as exc:
        raise UsageError(f"cannot write to {out_dir}: {exc.strerror or exc}") from None
    bad = sum(r.status != "ok" for r in results)
    click.echo(f"{len(results)} runs ({bad} not finished): {csv_path}, {svg_path}", err=True)
