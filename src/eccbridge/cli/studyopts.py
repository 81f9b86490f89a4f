"""Options shared by the study commands (``sweep``, ``optimize``): where the runs execute."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import click

F = TypeVar("F", bound=Callable[..., Any])


def executor_options(func: F) -> F:
    """``--workers N`` (local processes) and ``--scheduler tcp://HOST:PORT|local:N`` (Dask)."""
    func = click.option(
        "--scheduler", default=None, metavar="tcp://HOST:PORT|local:N",
        help="Run on a Dask cluster (the 'dask' extra): a scheduler's address, or local:N for N "
        "worker processes started here on 127.0.0.1. Default: local processes.",
    )(func)  # fmt: skip
    return click.option(
        "--workers", type=int, default=None, help="Local processes (default: all cores)."
    )(func)
