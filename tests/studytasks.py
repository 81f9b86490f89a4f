"""Task functions for the executor tests: importable by worker processes (local and Dask)."""

from __future__ import annotations

import time
from pathlib import Path


def slow_double(item: tuple[int, float]) -> int:
    """``2 * n`` after sleeping the given seconds."""
    n, sleep_s = item
    time.sleep(sleep_s)
    return 2 * n


def flaky(item: tuple[int, str]) -> int:
    """Item 3 fails on its first attempt only (a marker file remembers it across processes);
    item 5 always fails; the others return their number."""
    n, marker = item
    if n == 3:
        path = Path(f"{marker}.{n}")
        if not path.exists():
            path.write_text("tried")
            raise RuntimeError("first attempt fails")
    if n == 5:
        raise ValueError("always fails")
    return n
