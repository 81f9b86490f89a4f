"""``eccbridge replay``: turn a CSV of ``run``/``goto`` or ``simulate`` into a Rerun recording.

Old runs were recorded as CSV only; replay gives them the same entities, drawing and blueprint
as a live recording (the same column code, :class:`~eccbridge.recording.rerun_logger.ColumnLogger`),
so they can be looked at again. The kind of CSV is told by its header. What a CSV does not hold
is not invented: no forces or true wheel angles for a run (the drawing's dials then come from
the encoder counts, with ``--counts-per-rev``), no telemetry for a simulation. ``--mcap`` writes
the same signals as MCAP (a CSV has no wall clock: its times are device time).
"""

from __future__ import annotations

import csv
from dataclasses import replace
from pathlib import Path

import click
import numpy as np
import numpy.typing as npt

from eccbridge.cli.common import OneLineCommand, one_line_errors
from eccbridge.cli.recordopts import (
    RecordingRequest,
    close_recording,
    open_recording,
    recording_options,
)
from eccbridge.errors import UsageError
from eccbridge.recording.columns import BASE_COLUMNS, MODEL, TRUTH_COLUMNS

SIMULATE_COLUMNS = tuple(c.name for c in MODEL)
"""``eccbridge simulate``'s CSV header (kept equal to ``cli.simulate.CSV_COLUMNS`` by a test)."""
INT_COLUMNS = frozenset({"seq", "enc0", "enc1", "flags", "mode0", "mode1"})
BATCH_ROWS = 50_000
"""Rows sent per batch: bounds the memory of a long CSV's columns."""


def _kind(header: list[str], path: Path) -> str:
    own = tuple(h for h in header if not h.startswith("pose_"))  # run --pose adds pose_* columns
    if own in (BASE_COLUMNS, BASE_COLUMNS + TRUTH_COLUMNS):
        return "run"
    if tuple(header) == SIMULATE_COLUMNS:
        return "simulate"
    shown = ",".join(header)[:60]
    raise UsageError(f"{path} is not a CSV of eccbridge run or simulate (header: {shown!r})")


def _columns(
    header: list[str], rows: list[list[str]], kind: str, path: Path, first_line: int
) -> dict[str, npt.NDArray[np.generic]]:
    cols: dict[str, npt.NDArray[np.generic]] = {}
    for j, name in enumerate(header):
        try:
            values = [r[j] for r in rows]
        except IndexError:
            bad = next(i for i, r in enumerate(rows) if len(r) <= j)
            raise UsageError(f"{path}:{first_line + bad}: too few fields") from None
        if kind == "simulate" and name == "mode":
            cols[name] = np.array(values)
            continue
        try:
            arr = np.array([float(v) for v in values], dtype=np.float64)
        except ValueError:
            bad = next(i for i, v in enumerate(values) if not _is_float(v))
            raise UsageError(
                f"{path}:{first_line + bad}: {name} is not a number: {values[bad]!r}"
            ) from None
        cols[name] = arr.astype(np.int64) if name in INT_COLUMNS else arr
    return cols


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


@click.command(
    cls=OneLineCommand,
    help="Turn FILE.csv, written by run, goto or simulate, into a Rerun recording (--save, "
    "default FILE.rrd next to it when nothing else is asked), a live view (--viewer, --connect) "
    "or an MCAP file (--mcap).",
)
@click.argument("csv_path", metavar="FILE.csv", type=click.Path(path_type=Path))
@click.option(
    "--counts-per-rev", type=click.IntRange(1, 1_000_000), default=1920, show_default=True,
    help="Encoder counts per wheel revolution of the rig that wrote a run's CSV.",
)  # fmt: skip
@recording_options
@one_line_errors
def command(csv_path: Path, counts_per_rev: int, recording: RecordingRequest) -> None:
    """Read the header (the kind), then the rows in batches, and log them as columns."""
    if csv_path.exists() and not csv_path.is_file():  # /dev/full reads NUL bytes for ever
        raise UsageError(f"cannot read {csv_path}: not a regular file")
    try:
        fh = csv_path.open(newline="", encoding="ascii")
    except OSError as exc:
        raise UsageError(f"cannot read {csv_path}: {exc.strerror or exc}") from None
    with fh:
        reader = csv.reader(fh)
        try:
            header = next(reader, [])
        except (csv.Error, UnicodeDecodeError) as exc:
            raise UsageError(
                f"{csv_path} is not a CSV of eccbridge run or simulate: {exc}"
            ) from None
        kind = _kind(header, csv_path)
        if not recording.any:
            recording = replace(recording, save=csv_path.with_suffix(".rrd"))
        meta = {"command": "replay", "source": str(csv_path), "kind": f"CSV of {kind}"}
        if kind == "run":
            meta["counts_per_rev"] = str(counts_per_rev)
        recorders = open_recording(recording, meta, counts_per_rev=counts_per_rev)
        rows_total = 0
        try:
            line = 2
            while True:
                try:
                    rows = [r for _, r in zip(range(BATCH_ROWS), reader, strict=False) if r]
                except (csv.Error, UnicodeDecodeError) as exc:
                    raise UsageError(f"{csv_path}: unreadable row: {exc}") from None
                if not rows:
                    break
                cols = _columns(header, rows, kind, csv_path, line)
                line += len(rows)
                rows_total += len(rows)
                if recorders is None:
                    continue
                if kind == "run":
                    recorders.log_run(cols)
                else:
                    recorders.log_model(cols)
        finally:
            close_recording(recorders)
    if rows_total == 0:
        raise UsageError(f"{csv_path} has a header but no rows")
    where = " and ".join(recording.outputs())
    click.echo(f"replayed {rows_total} rows of a {kind} CSV to {where}")
