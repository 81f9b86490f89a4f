"""``eccbridge ports``: the serial ports of this machine, one per line."""

from __future__ import annotations

import click
from serial.tools import list_ports

from eccbridge.cli.common import OneLineCommand, one_line_errors


@click.command(cls=OneLineCommand)
@one_line_errors
def command() -> None:
    """List serial ports (device, description, hardware id); Arduinos show as ttyACM/ttyUSB."""
    found = sorted(list_ports.comports(), key=lambda p: p.device)
    if not found:
        click.echo("no serial ports found", err=True)
        return
    for info in found:
        click.echo(f"{info.device}\t{info.description}\t{info.hwid}")
