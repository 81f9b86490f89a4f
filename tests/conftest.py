"""Shared test set-up."""

from __future__ import annotations

from hypothesis import settings

# Property tests check values, not speed: on a loaded 2-core CI machine an example can take
# seconds, so no per-example deadline, and the same examples on every run.
settings.register_profile("eccbridge", deadline=None, derandomize=True)
settings.load_profile("eccbridge")
