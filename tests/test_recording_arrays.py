"""Telemetry as arrays in Python: TelemetryRecorder, to_numpy(), to_dataframe(), read_csv()."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from eccbridge.errors import UsageError
from eccbridge.recording import (
    BASE_COLUMNS,
    TRUTH_COLUMNS,
    CsvWriter,
    TelemetryRecorder,
    TelemetryTable,
)
from eccbridge.recording.columns import TRUTH_EXTRA
from eccbridge.rig import Rig


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[TelemetryRecorder, Path]:
    """One second of telemetry with ground truth (lockstep rig), recorded and written as CSV."""
    path = tmp_path_factory.mktemp("arrays") / "r.csv"
    with Rig.open("sim://?lockstep=1") as rig, CsvWriter(path, truth=True) as csv:
        recorder = TelemetryRecorder(rig, chunk=64)  # several chunks: the merge is exercised
        rig.add_listener(csv)
        with recorder:
            rig.set_telemetry(200, ground_truth=True)
            rig.set_duty(d0=-1.0)
            rig.sleep(1.0)
        rig.remove_listener(csv)
    return recorder, path


def test_columns_types_and_order(recorded: tuple[TelemetryRecorder, Path]) -> None:
    recorder, _ = recorded
    table = recorder.table()
    assert len(table) == len(recorder) > 60  # 76 Hz: the cap with ground truth at 115200
    extra = tuple(c.name for c in TRUTH_EXTRA)
    assert tuple(table.names) == BASE_COLUMNS + TRUTH_COLUMNS + extra
    assert table["enc0"].dtype == np.int64 and table["w0_rad_s"].dtype == np.float64
    assert np.all(np.diff(table["t_s"]) > 0) and np.all(np.diff(table["seq"]) == 1)
    assert table["enc0"][-1] < -1000  # duty -1 turns wheel 0 backwards
    assert np.isfinite(table["x_m"]).all() and table["x_m"][-1] > table["x_m"][0]


def test_to_numpy_is_one_record_per_sample(recorded: tuple[TelemetryRecorder, Path]) -> None:
    recorder, _ = recorded
    arr = recorder.to_numpy()
    table = recorder.table()
    assert arr.shape == (len(table),)
    assert arr.dtype["seq"] == np.int64 and arr.dtype["duty0"] == np.float64
    np.testing.assert_array_equal(arr["enc0"], table["enc0"])
    assert arr[-1]["t_s"] == table["t_s"][-1]


def test_to_dataframe(recorded: tuple[TelemetryRecorder, Path]) -> None:
    recorder, _ = recorded
    df = recorder.to_dataframe()
    assert list(df.columns) == recorder.table().names
    assert df["enc0"].dtype == np.int64 and df["mode1"].dtype == np.int64
    assert df["w1_rad_s"].dtype == np.float64  # wheel 1 still: all zero, still floats
    assert (df["w1_rad_s"] == 0.0).all()


def test_read_csv_gives_the_same_numbers(recorded: tuple[TelemetryRecorder, Path]) -> None:
    recorder, path = recorded
    live, back = recorder.table(), TelemetryTable.read_csv(path)
    assert back.names == list(BASE_COLUMNS + TRUTH_COLUMNS)
    for name in back.names:
        assert back[name].dtype == live[name].dtype, name
        np.testing.assert_allclose(back[name], live[name], rtol=1e-5, atol=1e-5)


def test_without_pandas_one_clear_error(
    recorded: tuple[TelemetryRecorder, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas now raises ImportError
    with pytest.raises(UsageError, match="needs pandas"):
        recorded[0].to_dataframe()


def test_bad_csv(tmp_path: Path) -> None:
    bad = tmp_path / "b.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(UsageError, match="not a CSV of eccbridge run"):
        TelemetryTable.read_csv(bad)
    with pytest.raises(ValueError, match="different lengths"):
        TelemetryTable({"t_s": [0.0, 1.0], "seq": [1]})
    assert len(TelemetryTable({})) == 0
