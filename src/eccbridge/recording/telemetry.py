"""A run's telemetry as arrays, in Python: ``to_numpy()`` and ``to_dataframe()``.

::

    from eccbridge.recording import TelemetryRecorder, TelemetryTable

    with Rig.open("sim://?lockstep=1") as rig, TelemetryRecorder(rig) as recorder:
        rig.set_telemetry(500, ground_truth=True)
        rig.set_duty(d0=-1.0)
        rig.sleep(2.0)
    table = recorder.table()
    table["w0_rad_s"]                 # one numpy array per column (names and units: columns.py)
    table.to_numpy()                  # one structured array, a record per sample
    table.to_dataframe()              # a pandas DataFrame (pandas is not a dependency)
    TelemetryTable.read_csv("run.csv")   # the same from a CSV of `eccbridge run` or `goto`

The recorder is a rig listener: it keeps samples in memory and turns them into columns every
``chunk`` samples (so an hour at 1 kHz is ~0.3 GB of arrays, not of Python objects); the rig calls
it on its reader thread, where appending to a list is all it does. Integer columns stay integers
and float columns floats, whatever their values (an all-zero column is float64).
"""

from __future__ import annotations

import csv
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from eccbridge.errors import UsageError
from eccbridge.recording.columns import BY_NAME, Columns, samples_to_columns
from eccbridge.rig.samples import Sample

if TYPE_CHECKING:  # pandas is optional: imported by to_dataframe only
    import pandas as pd  # type: ignore[import-untyped]  # pandas ships no stubs

    from eccbridge.rig import Rig


def _dtype(name: str) -> str:
    column = BY_NAME.get(name)
    return column.dtype if column is not None else "float64"


class TelemetryTable:
    """Columns of equal length, by name (``t_s``, ``enc0``, ``x_m`` ...; see columns.py)."""

    def __init__(self, columns: Mapping[str, npt.ArrayLike]) -> None:
        self.columns: Columns = {k: np.asarray(v, dtype=_dtype(k)) for k, v in columns.items()}
        lengths = {v.shape[0] for v in self.columns.values()}
        if len(lengths) > 1:
            raise ValueError(f"columns of different lengths: {sorted(lengths)}")

    @classmethod
    def from_samples(cls, samples: list[Sample]) -> TelemetryTable:
        """The table of rig samples."""
        return cls(samples_to_columns(samples))

    @classmethod
    def read_csv(cls, path: str | Path) -> TelemetryTable:
        """The table of a CSV written by ``eccbridge run`` or ``goto`` (``nan``: lost truth)."""
        path = Path(path)
        try:
            with path.open(newline="", encoding="ascii") as fh:
                reader = csv.reader(fh)
                header = next(reader, [])
                rows = [r for r in reader if r]
        except (OSError, UnicodeDecodeError, csv.Error) as exc:
            raise UsageError(f"cannot read {path}: {exc}") from None
        unknown = [h for h in header if h not in BY_NAME]
        if not header or unknown:
            raise UsageError(f"{path} is not a CSV of eccbridge run (columns {unknown or header})")
        try:
            data = np.array(rows, dtype=np.float64).reshape(-1, len(header))
        except ValueError as exc:
            raise UsageError(f"{path}: a row is not numbers: {exc}") from None
        return cls({name: data[:, i] for i, name in enumerate(header)})

    def __len__(self) -> int:
        return next(iter(self.columns.values())).shape[0] if self.columns else 0

    def __getitem__(self, name: str) -> npt.NDArray[np.generic]:
        return self.columns[name]

    def __contains__(self, name: object) -> bool:
        return name in self.columns

    @property
    def names(self) -> list[str]:
        """The column names, in order."""
        return list(self.columns)

    def to_numpy(self) -> npt.NDArray[np.void]:
        """One structured array, a record per sample, a field per column (with its type)."""
        dtype = np.dtype([(name, col.dtype) for name, col in self.columns.items()])
        out = np.empty(len(self), dtype=dtype)
        for name, col in self.columns.items():
            out[name] = col
        return out

    def to_dataframe(self) -> pd.DataFrame:
        """A pandas DataFrame of the columns; needs pandas (``pip install pandas``)."""
        try:
            import pandas as pd
        except ImportError:
            raise UsageError("to_dataframe() needs pandas: pip install pandas") from None
        return pd.DataFrame(self.columns)


class TelemetryRecorder:
    """A rig listener that keeps every sample; :meth:`table` gives them as arrays.

    As a context manager with a rig it attaches itself on entry and detaches on exit; without
    one, add it with ``rig.add_listener(recorder)``.
    """

    def __init__(self, rig: Rig | None = None, *, chunk: int = 10_000) -> None:
        self.rig = rig
        self.chunk = chunk
        self._samples: list[Sample] = []
        self._chunks: list[Columns] = []
        self._lock = threading.Lock()

    def __call__(self, sample: Sample) -> None:
        self._samples.append(sample)
        if len(self._samples) >= self.chunk:
            with self._lock:
                batch, self._samples = self._samples, []
                self._chunks.append(samples_to_columns(batch))

    def __len__(self) -> int:
        return len(self._samples) + sum(len(c["t_s"]) for c in self._chunks)

    def table(self) -> TelemetryTable:
        """Everything recorded so far, as a :class:`TelemetryTable`."""
        with self._lock:
            parts = [*self._chunks, samples_to_columns(list(self._samples))]
        names: dict[str, None] = {}
        for part in parts:
            names.update(dict.fromkeys(part))
        merged: dict[str, Any] = {}
        for name in names:
            merged[name] = np.concatenate(
                [p[name] if name in p else np.full(len(p["t_s"]), np.nan) for p in parts]
            )
        return TelemetryTable(merged)

    def to_numpy(self) -> npt.NDArray[np.void]:
        """:meth:`TelemetryTable.to_numpy` of everything recorded so far."""
        return self.table().to_numpy()

    def to_dataframe(self) -> pd.DataFrame:
        """:meth:`TelemetryTable.to_dataframe` of everything recorded so far."""
        return self.table().to_dataframe()

    def __enter__(self) -> TelemetryRecorder:
        if self.rig is not None:
            self.rig.add_listener(self)
        return self

    def __exit__(self, *exc: object) -> None:
        if self.rig is not None:
            self.rig.remove_listener(self)
