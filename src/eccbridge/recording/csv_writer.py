"""The CSV listener: one row per telemetry sample, written as it comes.

The file is line-buffered and flushed at least every ``flush_s`` seconds of wall time (default
0.1 s), so a crash or a pulled cable loses at most the rows of the last tenth of a second, and a
``tail -f`` sees the run live. Values are written from the decoded frames only (a frame that
failed its CRC never reaches here), and non-finite floats are written as ``nan``, never as a
corrupt number. A float is always written as one (``0.0``, ``100000.0``, ``1e-07``), so a reader
that guesses types from the text (pandas) gives float columns even when every value is whole.
Columns, types and units: :mod:`eccbridge.recording.columns` (docs/recording.md).
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TextIO

from eccbridge.errors import UsageError
from eccbridge.recording.columns import BASE_COLUMNS, TRUTH_COLUMNS
from eccbridge.rig.samples import Sample


def _f(x: float) -> str:
    """Six significant digits, always readable as a float (never ``0`` or ``100000``)."""
    if not math.isfinite(x):
        return "nan"
    text = f"{x:.6g}"
    return text if "." in text or "e" in text else text + ".0"


class CsvWriter:
    """A rig listener writing samples to ``path`` (``truth`` adds the ground-truth columns,
    ``extra_columns`` more columns whose values ``extra(sample)`` gives, e.g. a camera's pose).

    A path that cannot be opened is a :class:`UsageError` naming it, for every command alike.
    """

    def __init__(
        self,
        path: Path,
        *,
        truth: bool = False,
        flush_s: float = 0.1,
        extra_columns: Sequence[str] = (),
        extra: Callable[[Sample], Sequence[float]] | None = None,
    ) -> None:
        self.path = path
        self.truth = truth
        self.extra = extra if extra_columns else None
        self.flush_s = flush_s
        self.rows = 0
        columns = BASE_COLUMNS + (TRUTH_COLUMNS if truth else ()) + tuple(extra_columns)
        try:
            self._file: TextIO = path.open("w", encoding="ascii", newline="", buffering=1)
            self._write(",".join(columns) + "\n")
        except OSError as exc:  # /dev/full, /proc/version: the header is written at once
            raise UsageError(f"cannot write {path}: {exc.strerror or exc}") from None
        self._last_flush = time.monotonic()

    def _write(self, text: str) -> None:
        """Write, turning a full or failing file into one clear error (the rig reports it)."""
        try:
            self._file.write(text)
        except OSError as exc:
            raise UsageError(f"cannot write {self.path}: {exc.strerror or exc}") from None

    def __call__(self, sample: Sample) -> None:
        t = sample.telemetry
        row = (
            f"{sample.t_s:.6f},{sample.seq},{t.enc0},{t.enc1},{_f(t.w0_rad_s)},{_f(t.w1_rad_s)},"
            f"{_f(t.sp0_rad_s)},{_f(t.sp1_rad_s)},{sample.duty0:.5f},{sample.duty1:.5f},"
            f"{t.flags},{t.mode0},{t.mode1}"
        )
        if self.truth:
            g = sample.truth
            row += ",nan,nan,nan" if g is None else f",{_f(g.x_m)},{_f(g.y_m)},{_f(g.theta_rad)}"
        if self.extra is not None:
            row += "".join(f",{_f(v)}" for v in self.extra(sample))
        self._write(row + "\n")  # line-buffered: reaches the OS at once
        self.rows += 1
        now = time.monotonic()
        if now - self._last_flush >= self.flush_s:
            self._file.flush()
            self._last_flush = now

    def close(self) -> None:
        """Flush and close (idempotent)."""
        if not self._file.closed:
            with contextlib.suppress(OSError):  # already reported by the write that failed
                self._file.flush()
            with contextlib.suppress(OSError):
                self._file.close()

    def __enter__(self) -> CsvWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
