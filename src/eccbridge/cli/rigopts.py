"""Options and helpers shared by the commands that talk to a rig (info, stop, run, goto)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import click

from eccbridge.cli.values import FiniteFloat
from eccbridge.rig import DEFAULT_BAUD, Rig

_COMMAND_TIMEOUT = "eccbridge.command_timeout_s"

F = TypeVar("F", bound=Callable[..., Any])

PORT_HELP = (
    "Device path (/dev/ttyACM0), pyserial URL (sim://?mu=0.3, socket://HOST:PORT) or auto (the "
    "one board plugged in); default: $ECCBRIDGE_PORT, else auto."
)


def port_argument(func: F) -> F:
    """``PORT``, optional: :func:`open_rig` resolves a missing one and ``auto``."""
    return click.argument("port", required=False, default=None)(func)


def port_option(func: F) -> F:
    """``--port``, optional in the same way (``run``, ``goto``)."""
    return click.option("--port", default=None, help=f"The rig. {PORT_HELP}")(func)


def baud_option(func: F) -> F:
    """``--baud``: the line rate of a real port (URLs set their own)."""
    return click.option(
        "--baud", type=click.IntRange(1, 4_000_000), default=DEFAULT_BAUD, show_default=True,
        help="Baud rate of a device path.",
    )(func)  # fmt: skip


def _keep_command_timeout(ctx: click.Context, _param: click.Parameter, value: Any) -> None:
    ctx.meta[_COMMAND_TIMEOUT] = value


def connect_options(func: F) -> F:
    """``--connect-timeout``, ``--reset-wait`` and ``--command-timeout``.

    ``--command-timeout`` reaches :func:`open_rig` through the click context rather than as a
    parameter, so that every rig command has it without a change to its signature.
    """
    func = click.option(
        "--connect-timeout", "connect_timeout_s", type=FiniteFloat(0.1, 600), default=5.0,
        show_default=True, help="Seconds to keep trying HELLO before giving up.",
    )(func)  # fmt: skip
    func = click.option(
        "--command-timeout", type=FiniteFloat(0.001, 60), default=None, expose_value=False,
        callback=_keep_command_timeout, metavar="S",
        help="Seconds one try of a command waits for its answer (default: from the measured "
        "round trip, at least 0.1).",
    )(func)  # fmt: skip
    return click.option(
        "--reset-wait", "reset_wait_s", type=FiniteFloat(0, 60), default=None,
        help="Seconds the board stays silent after the port opens (default 1.7 for device paths, "
        "0 for URLs; an EVENT(BOOT) ends it early).",
    )(func)  # fmt: skip


def open_rig(
    port: str | None,
    baud: int,
    connect_timeout_s: float,
    reset_wait_s: float | None,
    **kwargs: Any,
) -> Rig:
    """Open the rig with the command line's settings (``--command-timeout`` included); no
    port or ``auto`` is $ECCBRIDGE_PORT or the one board plugged in
    (:func:`eccbridge.rig.discovery.resolve_port`)."""
    from eccbridge.rig.discovery import resolve_port

    port = resolve_port(port)
    ctx = click.get_current_context(silent=True)
    if ctx is not None and ctx.meta.get(_COMMAND_TIMEOUT) is not None:
        kwargs.setdefault("command_timeout_s", ctx.meta[_COMMAND_TIMEOUT])
    return Rig.open(
        port, baud, connect_timeout_s=connect_timeout_s, reset_wait_s=reset_wait_s, **kwargs
    )
