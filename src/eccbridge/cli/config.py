"""``eccbridge config PORT get|set|reset|export|import``: the settings kept on the board.

The settings record of docs/protocol.md 3.2 (counts per revolution, polarities, speed-loop gains,
watchdog, telemetry rate, a name), read and written through :class:`eccbridge.rig.Rig`. Every
value is checked on the host before it reaches the device; ``set`` and ``import`` change only the
settings they name, and the device stops both wheels while it takes them.
"""

from __future__ import annotations

import json
import sys
from datetime import UTC, datetime
from pathlib import Path

import click

from eccbridge import protocol as p
from eccbridge.cli.common import OneLineCommand, one_line_errors
from eccbridge.cli.rigopts import PORT_HELP, baud_option, connect_options, open_rig, port_from_both
from eccbridge.errors import UsageError
from eccbridge.rig import Rig
from eccbridge.rig import settings as st
from eccbridge.rig.samples import settings_status_text

ACTIONS = ("get", "set", "reset", "export", "import")

HELP = f"""Read or change the settings kept on the rig's board.

\b
  eccbridge config PORT get [NAME] [--json]   print the settings (or one)
  eccbridge config PORT set NAME=VALUE ...    change settings, keep the rest
  eccbridge config PORT reset                 the firmware's defaults
  eccbridge config PORT export FILE|-         write them as TOML
  eccbridge config PORT import FILE           set those a TOML file names

The settings: {", ".join(st.NAMES)}. Polarities take 0/1 or true/false, the name up to
{p.NAME_BYTES} ASCII characters. PORT: {PORT_HELP}"""


def _pairs(args: tuple[str, ...]) -> dict[str, str]:
    """``NAME=VALUE`` arguments, each name known."""
    if not args:
        raise UsageError("set needs NAME=VALUE arguments, e.g. kp0=0.12 name=rig-1")
    out: dict[str, str] = {}
    for arg in args:
        name, sep, value = arg.partition("=")
        if not sep or not name:
            raise UsageError(f"set wants NAME=VALUE, not {arg!r}")
        st.parse(name.strip(), value)  # every value checked before the port is opened
        out[name.strip()] = value
    return out


def _show(rig: Rig, record: p.SetSettings, name: str | None, as_json: bool) -> None:
    values = st.as_dict(record)
    if name is not None and name not in values:
        raise UsageError(f"unknown setting {name!r}; the settings are: {', '.join(st.NAMES)}")
    assert rig.info is not None
    status = settings_status_text(rig.info.reply.settings)
    if as_json:
        doc: dict[str, object] = {name: values[name]} if name else {
            "port": rig.port_name, "status": status, "settings": values,
        }  # fmt: skip
        click.echo(json.dumps(doc))
    elif name is not None:
        click.echo(st.format_value(values[name]))
    else:
        click.echo(f"# {rig.port_name}: settings {status}")
        for key, value in values.items():
            click.echo(f"{key} = {st.format_value(value)}")


def _changed(rig: Rig, what: str, record: p.SetSettings) -> None:
    click.echo(f"{rig.port_name}: {what}, stored on the device (both wheels were stopped)")
    for key, value in st.as_dict(record).items():
        click.echo(f"  {key} = {st.format_value(value)}")


def _split(
    words: tuple[str, ...], port_option: str | None
) -> tuple[str | None, str, tuple[str, ...]]:
    """PORT (the argument or ``--port``, as every rig command takes it), ACTION, the rest."""
    if words and words[0] in ACTIONS:  # config --port P get ... (or no port at all)
        positional, rest = None, words
    else:
        positional, rest = (words[0] if words else None), words[1:]
    source = click.get_current_context().get_parameter_source("port_option")
    port = port_from_both(positional, port_option, source)
    if not rest or rest[0] not in ACTIONS:
        choices = ", ".join(repr(a) for a in ACTIONS)
        given = f"{rest[0]!r} is not one of {choices}" if rest else f"missing, one of {choices}"
        raise UsageError(f"Invalid value for 'ACTION': {given}")
    return port, rest[0], rest[1:]


@click.command(cls=OneLineCommand, help=HELP)
@click.option("--port", "port_option", metavar="PORT", default=None,
              help="The rig, instead of the PORT argument: device path or URL.")  # fmt: skip
@click.argument("words", nargs=-1, metavar="[PORT] ACTION [NAME | NAME=VALUE... | FILE]")
@click.option("--json", "as_json", is_flag=True, help="get: print JSON instead of lines.")
@baud_option
@connect_options
@one_line_errors
def command(
    port_option: str | None,
    words: tuple[str, ...],
    as_json: bool,
    baud: int,
    connect_timeout_s: float,
    reset_wait_s: float | None,
) -> None:
    """One action on the settings; the values of set and import are checked before connecting."""
    port, action, args = _split(words, port_option)
    changes: dict[str, st.Value] = {}
    if action == "set":
        changes.update(_pairs(args))
    elif action == "import":
        if len(args) != 1:
            raise UsageError("import needs one FILE")
        path = Path(args[0])
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise UsageError(f"cannot read {path}: {exc}") from None
        changes.update(st.from_toml(text, str(path)))
        for name, value in changes.items():
            st.parse(name, value)
    elif (action == "get" and len(args) > 1) or (action in ("reset",) and args):
        raise UsageError(f"{action} takes {'at most one NAME' if action == 'get' else 'nothing'}")
    elif action == "export" and len(args) != 1:
        raise UsageError("export needs one FILE (or - for standard output)")
    with open_rig(port, baud, connect_timeout_s, reset_wait_s, stop_on_open=False) as rig:
        if action == "get":
            _show(rig, rig.get_settings(), args[0] if args else None, as_json)
        elif action in ("set", "import"):
            _changed(rig, f"{len(changes)} setting(s) set", rig.update_settings(changes))
        elif action == "reset":
            _changed(rig, "default settings", rig.reset_settings())
        else:
            stamp = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
            text = st.to_toml(rig.get_settings(), f"eccbridge settings of {port}, {stamp}")
            if args[0] == "-":
                sys.stdout.write(text)
            else:
                Path(args[0]).write_text(text, encoding="utf-8")
                click.echo(f"{port}: settings written to {args[0]}")
