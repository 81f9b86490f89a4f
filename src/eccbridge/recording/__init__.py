"""Listeners that record a run: the CSV writer (and, with its issue, the Rerun logger)."""

from eccbridge.recording.csv_writer import BASE_COLUMNS, TRUTH_COLUMNS, CsvWriter

__all__ = ["BASE_COLUMNS", "TRUTH_COLUMNS", "CsvWriter"]
