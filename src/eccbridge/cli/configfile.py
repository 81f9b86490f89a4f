"""Defaults from a config file: ``~/.config/eccbridge/config.toml``.

Where a value comes from, first match wins: the command line, then the environment
(``ECCBRIDGE_BAUD``, ...), then this file, then the built-in default. That order is click's own
for an option with ``envvar=`` and a context ``default_map``; this module only builds the map.

The file (path: ``--config FILE`` on the group, else ``ECCBRIDGE_CONFIG``, else
``$XDG_CONFIG_HOME/eccbridge/config.toml``, else ``~/.config/eccbridge/config.toml``)::

    baud = 1000000            # top level: for every command that has the option
    connect-timeout = 10

    [run]                     # a table: for one command, over the top level
    rate = 500
    no-progress = true

    [track.video]             # a subcommand's table (``[track]``: for all of track's)
    no-progress = true

Keys are the options' long names without the dashes (``connect-timeout``; ``connect_timeout``
works too), values TOML's types (a flag is ``true``/``false``, a repeatable option a list). A
broken file is one :class:`UsageError` line naming the file and the key: a TOML syntax error, a
table for no command, a key no command (or not that command) has, a value of the wrong type. An
explicitly given path that does not exist is an error; the default path may be absent.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import click

from eccbridge.errors import UsageError

CONFIG_ENV = "ECCBRIDGE_CONFIG"
"""Environment variable naming the config file (the group's ``--config`` wins over it)."""


def default_path() -> Path:
    """``$XDG_CONFIG_HOME/eccbridge/config.toml``, else ``~/.config/eccbridge/config.toml``."""
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "eccbridge" / "config.toml"


def load(path: Path | None) -> tuple[Path | None, dict[str, Any]]:
    """The file's path and contents (``path`` None: the default path, if it exists)."""
    explicit = path is not None
    path = path if path is not None else default_path()
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        if explicit:
            raise UsageError(f"config file {path} does not exist") from None
        return None, {}
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"cannot read config file {path}: {exc}") from None
    try:
        return path, tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"config file {path}: {exc}") from None


def _key(name: str) -> str:
    return name.replace("_", "-")


def option_keys(command: click.Command) -> dict[str, click.Option]:
    """The config keys of ``command``: each option's long names without the dashes."""
    keys: dict[str, click.Option] = {}
    for param in command.params:
        if isinstance(param, click.Option):
            for opt in (*param.opts, *param.secondary_opts):
                if opt.startswith("--"):
                    keys[opt[2:]] = param
    return keys


CommandPath = tuple[str, ...]
"""A command by its names from the group down: ``("run",)``, ``("track", "video")``."""


def command_tree(commands: Mapping[str, click.Command]) -> dict[CommandPath, click.Command]:
    """Every command and, under a command with subcommands (``track``), each of those."""
    out: dict[CommandPath, click.Command] = {}
    todo: list[tuple[CommandPath, click.Command]] = [((n,), c) for n, c in commands.items()]
    while todo:
        path, command = todo.pop()
        out[path] = command
        if isinstance(command, click.Group):
            todo += [((*path, n), c) for n, c in command.commands.items()]
    return out


def defaults_for(
    config: Mapping[str, Any], source: Path, name: str, commands: Mapping[str, click.Command]
) -> dict[str, Any]:
    """The ``default_map`` of command ``name`` (parameter name -> value; for a command with
    subcommands also subcommand -> its map, as click nests them), the whole file checked.

    ``commands`` are all the commands by name: a table must name one (``[track.video]`` a
    subcommand) and hold its options; a key applies to every command at or below its table
    that has the option (the top level: to every command), so a key meant for another command
    is no error, but a typo is; a deeper table wins; every value must suit its option.
    """
    tree = command_tree(commands)
    keys = {path: option_keys(command) for path, command in tree.items()}
    found: dict[CommandPath, dict[str, tuple[int, Any]]] = {}

    def walk(table: Mapping[str, Any], prefix: CommandPath) -> None:
        where = f"[{'.'.join(prefix)}] " if prefix else ""
        for raw, value in table.items():
            if isinstance(value, dict):
                if (*prefix, raw) not in tree:
                    raise UsageError(f"config file {source}: [{'.'.join((*prefix, raw))}] is "
                                     "not a command")  # fmt: skip
                walk(value, (*prefix, raw))
                continue
            owners = [p for p in tree if p[: len(prefix)] == prefix and _key(raw) in keys[p]]
            whose = f"eccbridge {' '.join(prefix)}" if prefix else "any command"
            for path in owners or [prefix or (name,)]:
                param = _checked(source, f"{where}{raw}", value, keys[path].get(_key(raw)),
                                 tree[path], whose)  # fmt: skip
                mine = found.setdefault(path, {})
                if param not in mine or mine[param][0] <= len(prefix):
                    mine[param] = (len(prefix), value)

    walk(config, ())

    def nested(path: CommandPath) -> dict[str, Any]:
        out: dict[str, Any] = {param: value for param, (_, value) in found.get(path, {}).items()}
        for sub in tree:
            if len(sub) == len(path) + 1 and sub[: len(path)] == path and (m := nested(sub)):
                out[sub[-1]] = m
        return out

    return nested((name,))


def _checked(
    source: Path,
    where: str,
    value: Any,
    param: click.Option | None,
    command: click.Command,
    whose: str,
) -> str:
    """The parameter name of a config entry whose option exists and accepts ``value``."""
    if param is None:
        raise UsageError(f"config file {source}: {where}: not an option of {whose}")
    try:
        param.type_cast_value(click.Context(command), value)
    except click.BadParameter as exc:
        raise UsageError(f"config file {source}: {where}: {exc.message}") from None
    assert param.name is not None
    return param.name
