"""What the library logs, shown on standard error the way the CLI talks: ``-v`` and ``-q``.

The library never prints: it logs under ``eccbridge.*`` (and the simulator under
``sim_backend.*``) through :mod:`logging`, and leaves the output to whoever runs it. The CLI shows
those records on standard error, at a level set by ``-v``/``-q`` (on the group, on the command,
or both: they add up):

======  ============================  =====================================================
level   shown                         format
======  ============================  =====================================================
-q      errors only                   (the command's own error is one line, never a record)
(none)  warnings                      ``eccbridge: warning: <message>``
-v      and progress notes (info)     ``eccbridge: <message>``
-vv     and debug records             ``eccbridge: debug: <logger>: <message>``
======  ============================  =====================================================

The handler resolves ``sys.stderr`` when it writes (click's test runner swaps it per call), and
configuring again replaces it, so one process can run many commands.
"""

from __future__ import annotations

import logging
import os

import click

LOGGERS = ("eccbridge", "sim_backend")
"""The library's logger roots."""

_LEVELS = {-1: logging.ERROR, 0: logging.WARNING, 1: logging.INFO}


class EchoHandler(logging.Handler):
    """Writes records with :func:`click.echo` to the current standard error."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            message = record.getMessage()
            if record.exc_info and record.levelno <= logging.DEBUG:
                message += "\n" + logging.Formatter().formatException(record.exc_info)
            if record.levelno >= logging.WARNING:
                text = f"eccbridge: {record.levelname.lower()}: {message}"
            elif record.levelno >= logging.INFO:
                text = f"eccbridge: {message}"
            else:
                text = f"eccbridge: debug: {record.name}: {message}"
            click.echo(text, err=True)
        except Exception:
            self.handleError(record)


_handler = EchoHandler()
_rust_log_is_ours = False


def level_for(verbosity: int) -> int:
    """The logging level of ``-v`` count minus ``-q`` count."""
    if verbosity >= 2:
        return logging.DEBUG
    return _LEVELS[max(verbosity, -1)]


def configure(verbosity: int) -> None:
    """Show the library's records at ``verbosity`` (see the module's table) on standard error.

    Also quiets Rerun's native logger (its own multi-line stderr output) unless ``-v`` asks for
    more or ``RUST_LOG`` is set by the user; it reads the variable when rerun is first loaded,
    which the CLI does only inside a recording command, after this.
    """
    level = level_for(verbosity)
    for name in LOGGERS:
        logger = logging.getLogger(name)
        logger.setLevel(level)
        if _handler not in logger.handlers:
            logger.addHandler(_handler)
        logger.propagate = False  # not twice through a handler someone put on the root
    global _rust_log_is_ours
    if "RUST_LOG" not in os.environ or _rust_log_is_ours:
        os.environ["RUST_LOG"] = "warn" if verbosity >= 1 else "off"
        _rust_log_is_ours = True
