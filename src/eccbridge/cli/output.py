"""A command's result for people or for programs: ``--json``.

A command that reports a result builds a :class:`Report` (facts, each with a key, a value for
programs and a line for people) and ends with ``report.emit()``. Give the command the
:func:`json_option` decorator and ``--json`` turns that output into one JSON document on standard
output (an object, keys in the order added); without it the lines are printed as before. Errors
are never part of the document: they stay one ``eccbridge: error:`` line on standard error with
their exit code, so a script checks the exit code first and parses standard output only on 0.
Progress and warnings go to standard error either way. Usage, in a command module::

    from eccbridge.cli.output import Report, json_option

    @click.command(cls=OneLineCommand)
    @json_option
    def command(...) -> None:
        report = Report("fit")
        report.add("rms_error_m", rms, f"rms error: {rms * 1e3:.2f} mm")
        report.emit()

Values are plain JSON: numbers (non-finite floats become ``null``), strings, booleans, lists and
objects; paths become strings. Keys carry the unit where one applies (``duration_s``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import click

F = TypeVar("F", bound=Callable[..., Any])

JSON_META = "eccbridge.json"
"""Where ``--json`` leaves its value in the click context's ``meta``."""


def _store(ctx: click.Context, _param: click.Parameter, value: bool) -> bool:
    ctx.meta[JSON_META] = value
    return value


def json_option(func: F) -> F:
    """``--json``: the command's report as one JSON document on standard output."""
    return click.option(
        "--json", "json_output", is_flag=True, expose_value=False, callback=_store,
        help="Print the result as one JSON document on standard output (errors stay one line "
        "on standard error).",
    )(func)  # fmt: skip


def json_wanted() -> bool:
    """Whether the running command was given ``--json``."""
    ctx = click.get_current_context(silent=True)
    return bool(ctx is not None and ctx.meta.get(JSON_META))


def plain(value: Any) -> Any:
    """``value`` as JSON types: non-finite floats are None, paths strings, tuples lists."""
    if isinstance(value, bool) or value is None or isinstance(value, int | str):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, Sequence):
        return [plain(v) for v in value]
    if hasattr(value, "item"):  # a numpy scalar
        return plain(value.item())
    raise TypeError(f"no JSON form for {type(value).__name__}")


class Report:
    """Ordered facts of one command's result: a JSON object and the lines people read."""

    def __init__(self, command: str) -> None:
        self.data: dict[str, Any] = {"command": command}
        self.lines: list[str] = []

    def add(self, key: str, value: Any, line: str | None = None) -> None:
        """A fact: ``key`` and ``value`` for ``--json``, ``line`` (if any) for people."""
        self.data[key] = plain(value)
        if line is not None:
            self.lines.append(line)

    def add_lines(self, key: str, lines: Sequence[str]) -> None:
        """Lines that are facts as they stand (a source's own summary): the list under ``key``
        for ``--json`` (left out when empty), the lines for people."""
        if lines:
            self.data[key] = list(lines)
            self.lines += lines

    def note(self, line: str) -> None:
        """A line for people only (what the JSON already holds in another form)."""
        self.lines.append(line)

    def emit(self, *, err: bool = False) -> None:
        """Print the report: JSON on standard output with ``--json``, else the lines.

        ``err``: where the lines go without ``--json`` (a command whose standard output carries
        data, such as ``simulate --csv -``, reports on standard error).
        """
        if json_wanted():
            click.echo(json.dumps(self.data, allow_nan=False))
            return
        for line in self.lines:
            click.echo(line, err=err)
