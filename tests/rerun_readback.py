"""Reading an ``.rrd`` back for the tests: series by entity, sorted by device time.

Kept apart so that each recording test compares the same way: what a viewer would show
(``rr.chunk.RrdReader``), against the CSV of the same run.
"""

from __future__ import annotations

import csv
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa  # type: ignore[import-untyped]  # pyarrow ships no stubs
import rerun as rr

RERUN = str(Path(sys.executable).with_name("rerun"))


@dataclass
class Series:
    """One entity's temporal rows: times in ns and the component's values, one row each."""

    t_ns: npt.NDArray[np.int64]
    values: list[Any]

    def array(self) -> npt.NDArray[np.float64]:
        """Scalars as an ``(n, k)`` float array."""
        return np.array(self.values, dtype=np.float64)


def read(path: Path, component: str = "Scalars:scalars") -> dict[str, Series]:
    """Every temporal ``component`` column of the recording, per entity, sorted by time."""
    parts: dict[str, list[tuple[npt.NDArray[np.int64], list[Any]]]] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        if "time" not in batch.schema.names or component not in batch.schema.names:
            continue
        t = batch.column("time").cast(pa.int64()).to_numpy()
        parts.setdefault(chunk.entity_path, []).append((t, batch.column(component).to_pylist()))
    out: dict[str, Series] = {}
    for entity, chunks in parts.items():
        t = np.concatenate([c[0] for c in chunks])
        values = [v for c in chunks for v in c[1]]
        order = np.argsort(t, kind="stable")
        out[entity] = Series(t[order], [values[i] for i in order])
    return out


def statics(path: Path) -> dict[str, dict[str, list[Any]]]:
    """The static rows: entity -> component -> values."""
    out: dict[str, dict[str, list[Any]]] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        if not chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if ":" in name:
                out.setdefault(chunk.entity_path, {})[name] = batch.column(name).to_pylist()
    return out


def blueprint_text(path: Path) -> str:
    """All the blueprint store's columns as text (to look for view names)."""
    reader = rr.chunk.RrdReader(path)
    stores = reader.blueprints()
    assert stores, "no blueprint in the recording"
    texts: list[str] = []
    for chunk in reader.stream(store=stores[0]):
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if ":" in name:  # components only (index columns are timestamps)
                texts.append(str(batch.column(name).to_pylist()))
    return " ".join(texts)


def verify(path: Path) -> subprocess.CompletedProcess[str]:
    """``rerun rrd verify PATH``."""
    return subprocess.run(
        [RERUN, "rrd", "verify", str(path)], capture_output=True, text=True, check=False
    )


def read_csv(path: Path) -> dict[str, npt.NDArray[np.float64]]:
    """A CSV of ours as float columns."""
    with path.open() as f:
        rows = list(csv.DictReader(f))
    assert rows, f"{path} is empty"
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0] if k != "mode"}


def entity_rows(path: Path) -> dict[str, int]:
    """Temporal rows per entity path (``/camera/image``...), whatever their components."""
    rows: dict[str, int] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        if not chunk.is_static:
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    return rows
