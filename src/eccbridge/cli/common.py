"""What every command shares: one line per failure, ``-v``/``-q``, ``-h``.

Every command is a :class:`OneLineCommand` (``@click.command(cls=OneLineCommand)``), which gives
it, without a line in the command itself:

- **one line per failure**: click's usage errors (an unknown option, text for a number, a file
  name with a NUL byte) and the library's errors (:class:`~eccbridge.errors.EccbridgeError`, with
  their exit codes) end in one ``eccbridge: error: ...`` line on standard error, Ctrl-C in
  ``interrupted`` and exit 130, SIGTERM in exit 143 (:mod:`eccbridge.rig.interrupt`), never a
  traceback or click's three-line usage report;
- ``-v``/``--verbose`` and ``-q``/``--quiet`` (counted, added to the group's), which set what the
  library's log shows (:mod:`eccbridge.cli.logs`);
- ``-h`` beside ``--help`` (the group's context settings, inherited).

:func:`one_line_errors` does the same for a function body that is not a command's.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from typing import Any, NoReturn, ParamSpec, TypeVar

import click

from eccbridge.cli import logs
from eccbridge.errors import EXIT_INTERRUPTED, EccbridgeError, UsageError

P = ParamSpec("P")
R = TypeVar("R")

CONTEXT_SETTINGS: dict[str, Any] = {"help_option_names": ["-h", "--help"]}
VERBOSITY_META = "eccbridge.verbosity"
"""The group's ``-v`` count minus its ``-q`` count, in the root context's ``meta``."""


def fail(message: str, exit_code: int) -> NoReturn:
    """Print ``eccbridge: error: <message>`` on stderr and exit with ``exit_code``."""
    click.echo(f"eccbridge: error: {message}", err=True)
    sys.exit(exit_code)


def usage_message(exc: click.UsageError) -> str:
    """click's message on one line (its hints on further lines are joined)."""
    return " ".join(exc.format_message().split())


def _fail_on_nul(exc: ValueError) -> None:
    """A file name with a NUL byte (the OS cannot take it) is a usage error; others re-raise."""
    if "null byte" not in str(exc):
        raise exc
    fail("a file name contains a NUL byte", UsageError.exit_code)


def one_line_errors(func: Callable[P, R]) -> Callable[P, R]:
    """Wrap a body so that library errors, Ctrl-C and SIGTERM end in one line.

    SIGTERM ends a command as Ctrl-C does (:mod:`eccbridge.rig.interrupt`), with exit code 143.
    """

    @functools.wraps(func)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        # here, not at the top: the group imports this module, and `eccbridge --help` should
        # not load the rig client (and numpy with it)
        from eccbridge.rig import interrupt

        with interrupt.handled():
            try:
                result = func(*args, **kwargs)
            except EccbridgeError as exc:
                fail(str(exc), exc.exit_code)
            except click.UsageError as exc:
                fail(usage_message(exc), UsageError.exit_code)
            except ValueError as exc:
                _fail_on_nul(exc)
                raise
            except KeyboardInterrupt as exc:
                if isinstance(exc, interrupt.Interrupted):
                    fail(exc.reason, exc.exit_code)
                fail("interrupted", EXIT_INTERRUPTED)
            late = interrupt.pending()  # a signal whose exception a finaliser swallowed
            if late is not None:
                fail(late.reason, late.exit_code)
            return result

    return wrapper


def verbosity_options() -> list[click.Parameter]:
    """``-v``/``--verbose`` and ``-q``/``--quiet``, counted."""
    return [
        click.Option(["-v", "--verbose"], count=True,
                     help="Show more of what happens (-v progress notes, -vv debug)."),
        click.Option(["-q", "--quiet"], count=True, help="Show errors only, no warnings."),
    ]  # fmt: skip


def group_verbosity(ctx: click.Context) -> int:
    """The group's ``-v`` minus ``-q`` (0 outside the group, e.g. a command invoked alone)."""
    value = ctx.find_root().meta.get(VERBOSITY_META, 0)
    return int(value)


class OneLineParsing(click.Command):
    """Parsing whose usage errors are one line and exit 2 (the group's and every command's)."""

    def make_context(
        self,
        info_name: str | None,
        args: list[str],
        parent: click.Context | None = None,
        **extra: Any,
    ) -> click.Context:
        try:
            return super().make_context(info_name, args, parent, **extra)
        except click.exceptions.NoArgsIsHelpError as exc:  # a bare group: its help, asked for
            click.echo(exc.ctx.get_help() if exc.ctx is not None else exc.format_message())
            raise click.exceptions.Exit(0) from None
        except click.UsageError as exc:
            fail(usage_message(exc), UsageError.exit_code)
        except ValueError as exc:  # click.Path stats the name: a NUL byte raises here
            _fail_on_nul(exc)
            raise


class OneLineCommand(OneLineParsing):
    """A click command whose every failure is one line, with ``-v``/``-q`` (module docstring)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("context_settings", {}).update(CONTEXT_SETTINGS)
        super().__init__(*args, **kwargs)
        self.params.extend(verbosity_options())

    def invoke(self, ctx: click.Context) -> Any:
        verbosity = ctx.params.pop("verbose", 0) - ctx.params.pop("quiet", 0)
        root = ctx.find_root().meta  # context meta is shared: a subcommand sees the sum
        root[VERBOSITY_META] = group_verbosity(ctx) + verbosity
        logs.configure(root[VERBOSITY_META])
        return one_line_errors(super().invoke)(ctx)


class OneLineGroup(OneLineCommand, click.Group):
    """A command with subcommands (``track``): one-line usage errors, and ``-v``/``-q`` that
    add to the program's and are added to by the subcommand's."""
