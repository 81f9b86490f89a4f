"""Task functions for the executor tests: importable by worker processes (local and Dask)."""

from __future__ import annotations

import os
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


def dies_once(item: tuple[int, str]) -> int:
    """Item 2 kills its worker process on its first attempt (a crash, not an exception)."""
    n, marker = item
    path = Path(f"{marker}.{n}")
    if n == 2 and not path.exists():
        path.write_text("died")
        os._exit(1)
    time.sleep(0.05)
    return n
