"""The run CSV: float columns load as floats, integer columns as integers (pandas, numpy, csv)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from eccbridge import protocol as p
from eccbridge.recording import BASE_COLUMNS, TRUTH_COLUMNS, CsvWriter
from eccbridge.recording.columns import BY_NAME
from eccbridge.rig import Sample


def _sample(i: int, w0: float, truth: bool) -> Sample:
    tel = p.Telemetry(i * 1000, i, 0, 0, w0, 0.0, 0.0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    g = p.GroundTruth(i * 1000, 0.0, 0.0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0) if truth else None
    return Sample(i / 1000.0, i, tel, g)


def test_all_zero_float_columns_load_as_floats(tmp_path: Path) -> None:
    path = tmp_path / "zero.csv"
    with CsvWriter(path, truth=True) as w:
        for i in range(5):
            w(_sample(i, 0.0, truth=True))  # every float quantity exactly zero
    df = pd.read_csv(path)
    assert tuple(df.columns) == BASE_COLUMNS + TRUTH_COLUMNS
    for name in df.columns:
        kind = "f" if BY_NAME[name].dtype == "float64" else "i"
        assert df[name].dtype.kind == kind, (name, df[name].dtype)


def test_whole_numbers_and_large_values_stay_floats(tmp_path: Path) -> None:
    path = tmp_path / "big.csv"
    values = [100000.0, 1234567.0, -3.0, 1e-7, math.nan, math.inf]
    with CsvWriter(path) as w:
        for i, v in enumerate(values):
            w(_sample(i, v, truth=False))
    df = pd.read_csv(path)
    assert df["w0_rad_s"].dtype == np.float64
    text = [line.split(",")[4] for line in path.read_text().splitlines()[1:]]
    assert text == ["100000.0", "1.23457e+06", "-3.0", "1e-07", "nan", "nan"]
    assert df["t_s"].dtype == np.float64 and df["seq"].dtype == np.int64


def test_the_docs_list_every_column_with_its_unit() -> None:
    """docs/recording.md's column tables are columns.py's (name, unit, type, meaning)."""
    from eccbridge.recording.columns import MODEL, POSE, TELEMETRY, TRUTH_EXTRA

    doc = (Path(__file__).resolve().parents[1] / "docs" / "recording.md").read_text()
    types = {"float64": "float", "int64": "integer", "str": "text"}
    for column in (*TELEMETRY, *POSE, *TRUTH_EXTRA, *MODEL):
        row = (
            f"| `{column.name}` | {column.unit or '-'} | {types[column.dtype]} | {column.meaning} |"
        )
        assert row in doc, row


def test_run_and_goto_start_without_numpy() -> None:
    """The CSV writer and the column tables need no numpy: importing it is a second or more of
    a loaded machine's start-up, which a rig command with ``--csv`` does not pay (the hostile
    pty tests give the host a few seconds to open a port that then goes away)."""
    code = (
        "import sys, eccbridge.cli.run, eccbridge.cli.goto, eccbridge.recording as r; "
        "r.CsvWriter; assert 'numpy' not in sys.modules, 'numpy'; "
        "r.TelemetryTable; assert 'numpy' in sys.modules"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
