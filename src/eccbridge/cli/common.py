"""Helpers shared by the CLI commands: turning library errors into one line and an exit code."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from typing import Any, ParamSpec, TypeVar

import click

from eccbridge.errors import EXIT_INTERRUPTED, EccbridgeError, UsageError
from eccbridge.rig import interrupt

P = ParamSpec("P")
R = TypeVar("R")


def fail(message: str, exit_code: int) -> None:
    """Print ``eccbridge: error: <message>`` on stderr and exit with ``exit_code``."""
    click.echo(f"eccbridge: error: {message}", err=True)
    sys.exit(exit_code)


def _fail_on_nul(exc: ValueError) -> None:
    """A file name with a NUL byte (the OS cannot take it) is a usage error; others re-raise."""
    if "null byte" not in str(exc):
        raise exc
    fail("a file name contains a NUL byte", UsageError.exit_code)


def one_line_errors(func: Callable[P, R]) -> Callable[P, R]:
    """Wrap a command body so that library errors, Ctrl-C and SIGTERM end in one line.

    SIGTERM ends a command as Ctrl-C does (:mod:`eccbridge.rig.interrupt`), with exit code 143.
    """

    @functools.wraps(func)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        with interrupt.handled():
            try:
                result = func(*args, **kwargs)
            except EccbridgeError as exc:
                fail(str(exc), exc.exit_code)
            except ValueError as exc:
                _fail_on_nul(exc)
            except KeyboardInterrupt as exc:
                if isinstance(exc, interrupt.Interrupted):
                    fail(exc.reason, exc.exit_code)
                fail("interrupted", EXIT_INTERRUPTED)
            late = interrupt.pending()  # a signal whose exception a finaliser swallowed
            if late is not None:
                fail(late.reason, late.exit_code)
            return result
        raise AssertionError("unreachable")

    return wrapper


class OneLineCommand(click.Command):
    """A click command whose option errors (text for a number...) are one line and exit 2.

    click's own report is three lines (usage, hint, error); every other failure of a command is
    one ``eccbridge: error:`` line, so bad options are too.
    """

    def make_context(
        self,
        info_name: str | None,
        args: list[str],
        parent: click.Context | None = None,
        **extra: Any,
    ) -> click.Context:
        try:
            return super().make_context(info_name, args, parent, **extra)
        except click.UsageError as exc:
            fail(exc.format_message().replace("\n", " "), UsageError.exit_code)
            raise AssertionError("unreachable") from None
        except ValueError as exc:  # click.Path stats the name: a NUL byte raises here
            _fail_on_nul(exc)
            raise AssertionError("unreachable") from None
