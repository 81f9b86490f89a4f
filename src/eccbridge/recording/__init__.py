"""Listeners and writers that record a run: CSV, arrays in Python, Rerun and MCAP.

- :class:`CsvWriter`: one CSV row per telemetry sample (``--csv``);
- :class:`TelemetryRecorder` / :class:`TelemetryTable`: the samples as numpy arrays or a pandas
  DataFrame, in Python;
- :mod:`eccbridge.recording.rerun_logger`: a Rerun recording or live view (``--save``,
  ``--viewer``, ``--connect``); imports rerun, so it is not imported here;
- :mod:`eccbridge.recording.mcap_writer`: the same signals as MCAP (``--mcap``, the ``mcap``
  extra).

Every one names its quantities from :mod:`eccbridge.recording.columns`.
"""

from typing import TYPE_CHECKING, Any

from eccbridge.recording.columns import BASE_COLUMNS, TRUTH_COLUMNS, samples_to_columns
from eccbridge.recording.csv_writer import CsvWriter

if TYPE_CHECKING:
    from eccbridge.recording.telemetry import TelemetryRecorder, TelemetryTable


def __getattr__(name: str) -> Any:
    """The array classes, imported on first use: they load numpy, which the CSV writer (and so
    ``eccbridge run --csv``) does without."""
    if name in ("TelemetryRecorder", "TelemetryTable"):
        from eccbridge.recording import telemetry

        return getattr(telemetry, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "BASE_COLUMNS",
    "TRUTH_COLUMNS",
    "CsvWriter",
    "TelemetryRecorder",
    "TelemetryTable",
    "samples_to_columns",
]
