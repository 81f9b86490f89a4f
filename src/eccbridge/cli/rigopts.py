"""Options shared by the commands that talk to a rig (info, stop, run, goto, and those to come).

A rig command takes the port, the line and the handshake settings with these decorators, so that
every command spells them the same way::

    @click.command(cls=OneLineCommand, help=f"... PORT: {PORT_HELP}")
    @port_option          # PORT or --port PORT -> the function's `port: str | None`
    @baud_option          # --baud (ECCBRIDGE_BAUD) -> `baud: int`
    @connect_options      # --connect-timeout, --reset-wait -> `connect_timeout_s`, `reset_wait_s`
    def command(port: str | None, baud: int, connect_timeout_s: float, reset_wait_s: float | None):
        with open_rig(port, baud, connect_timeout_s, reset_wait_s) as rig:
            ...

The port: ``eccbridge info sim://`` and ``eccbridge info --port sim://`` are the same; both at
once must agree; neither is ``$ECCBRIDGE_PORT`` or the one board plugged in (``auto``). The
config file's ``port`` key is the ``--port`` default (:mod:`eccbridge.cli.configfile`).
:func:`port_from_both` decides between the two forms; :func:`open_rig` resolves ``auto`` and a
missing one.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

import click
from click.core import ParameterSource

from eccbridge import protocol as p
from eccbridge.cli.output import Report
from eccbridge.cli.values import FiniteFloat
from eccbridge.errors import UsageError
from eccbridge.rig import DEFAULT_BAUD, DeviceInfo, Rig

_COMMAND_TIMEOUT = "eccbridge.command_timeout_s"

F = TypeVar("F", bound=Callable[..., Any])

PORT_HELP = (
    "Device path (/dev/ttyACM0), pyserial URL (sim://?mu=0.3, socket://HOST:PORT) or auto (the "
    "one board plugged in); default: $ECCBRIDGE_PORT, else auto."
)
BAUD_ENV = "ECCBRIDGE_BAUD"


def port_from_both(positional: str | None, option: str | None, option_source: Any) -> str | None:
    """The port from ``PORT`` and ``--port`` (whose value may come from the config file).

    ``None`` when neither is given: :func:`open_rig` then takes ``$ECCBRIDGE_PORT`` or the one
    board plugged in (``auto``, :func:`eccbridge.rig.discovery.resolve_port`).
    """
    if (
        positional is not None
        and option is not None
        and positional != option
        and option_source is ParameterSource.COMMANDLINE
    ):
        raise UsageError(f"the port twice, {positional!r} and --port {option!r}: give it once")
    port = positional if positional is not None else option
    if port is not None and not port.strip():
        raise UsageError(f"an empty port: eccbridge ... PORT or --port PORT ({PORT_HELP})")
    return port


def port_option(func: F) -> F:
    """``[PORT]`` and ``--port PORT``, handed to the command as one ``port`` argument."""

    @functools.wraps(func)
    def wrapper(*args: Any, port_argument: str | None, port_option: str | None, **kw: Any) -> Any:
        ctx = click.get_current_context()
        port = port_from_both(port_argument, port_option, ctx.get_parameter_source("port_option"))
        return func(*args, port=port, **kw)

    wrapper = click.argument("port_argument", metavar="[PORT]", required=False)(wrapper)
    wrapper = click.option(
        "--port", "port_option", metavar="PORT", default=None,
        help="The rig, instead of the PORT argument: device path or URL.",
    )(wrapper)  # fmt: skip
    return wrapper  # type: ignore[return-value]


port_argument = port_option
"""The same ``[PORT]``/``--port`` pair (every rig command takes both forms)."""


def baud_option(func: F) -> F:
    """``--baud``: the line rate of a real port (URLs set their own); ``ECCBRIDGE_BAUD``."""
    return click.option(
        "--baud", type=click.IntRange(1, 4_000_000), default=DEFAULT_BAUD, show_default=True,
        envvar=BAUD_ENV, show_envvar=True, help="Baud rate of a device path.",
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


def device_report(info: DeviceInfo) -> Report:
    """The handshake's facts: ``key: value`` lines (as ``eccbridge info``), or typed JSON."""
    r = info.reply
    out = Report("info")
    values = {
        "port": info.port,
        "board": info.board_name,
        "firmware": info.firmware,
        "protocol": r.protocol_version,
        "schema_hash": f"0x{r.schema_hash:08X}",
        "wheels": r.n_wheels,
        "counts_per_rev": r.counts_per_rev,
        "control_rate_hz": r.control_rate_hz,
        "max_telemetry_hz": r.max_telemetry_hz,
        "max_profile_points": r.max_profile_points,
        "watchdog_ms": r.watchdog_ms,
        "baud": r.baud,
        "capabilities": [str(c.name).lower() for c in p.Capability if r.capabilities & c],
    }
    for key, value in values.items():
        out.add(key, value)
    out.lines = info.lines()
    return out
