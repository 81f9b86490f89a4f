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


def defaults_for(
    config: Mapping[str, Any], source: Path, name: str, commands: Mapping[str, click.Command]
) -> dict[str, Any]:
    """The ``default_map`` of command ``name`` (parameter name -> value), the whole file checked.

    ``commands`` are all the commands by name: a table must name one and hold only its options;
    a top-level key must be an option of at least one (so that a key meant for another command
    is no error, but a typo is); every value must suit its option.
    """
    keys = {cmd: option_keys(command) for cmd, command in commands.items()}
    out: dict[str, Any] = {}
    for raw, value in config.items():
        if isinstance(value, dict):
            if raw not in commands:
                raise UsageError(f"config file {source}: [{raw}] is not a command")
            for sub, sub_value in value.items():
                param = _checked(source, f"[{raw}] {sub}", sub_value, keys[raw].get(_key(sub)),
                                 commands[raw], f"eccbridge {raw}")  # fmt: skip
                if raw == name:
                    out[param] = sub_value
            continue
        owners = [cmd for cmd in commands if _key(raw) in keys[cmd]] or [name]
        for cmd in owners:
            param = _checked(source, raw, value, keys[cmd].get(_key(raw)), commands[cmd],
                             "any command")  # fmt: skip
            if cmd == name:
                out.setdefault(param, value)  # the command's own table wins
    return out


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
